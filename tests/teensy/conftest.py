"""Builds the firmware's portable C code with the host compiler and runs the fake device on a real pty."""

from __future__ import annotations

import os
import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest
from teensy_fakes import C_FLAGS, C_SOURCES, FIRMWARE, TEST_RING_SLOTS, FakeDevice


def compiler() -> str:
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no host C compiler (cc) to build the fake device")
    return cc


@pytest.fixture(scope="session")
def c_build(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The fake device and a shared library of spectrobot_frame.c, both warning-free."""
    out = tmp_path_factory.mktemp("teensy-c")
    fake, lib = out / "fake_device", out / "libspectrobot_frame.so"
    cc = compiler()
    subprocess.run([cc, *C_FLAGS, f"-DSB_RING_SLOTS={TEST_RING_SLOTS}", "-o", str(fake),
                    str(FIRMWARE / "host" / "fake_device.c"), *map(str, C_SOURCES)], check=True)
    subprocess.run([cc, *C_FLAGS, f"-DSB_RING_SLOTS={TEST_RING_SLOTS}", "-shared", "-fPIC", "-o", str(lib),
                    *map(str, C_SOURCES)], check=True)
    return {"fake_device": fake, "lib": lib}


@pytest.fixture
def fake(c_build: dict[str, Path], tmp_path: Path) -> Iterator[FakeDevice]:
    device = FakeDevice(c_build["fake_device"], str(tmp_path / "ttyFAKE0"))
    yield device
    device.unplug()
