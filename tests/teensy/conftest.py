"""Builds the firmware's portable C code with the host compiler and runs the fake device on a real pty."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from system_parts import CC, missing
from teensy_fakes import FakeDevice, build, compiler


@pytest.fixture(scope="session")
def c_build(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The fake device and a shared library of spectrobot_frame.c, both warning-free."""
    cc = compiler()
    if cc is None:
        missing("a host C compiler (cc) to build the fake device", CC[1])
    return build(tmp_path_factory.mktemp("teensy-c"), cc)


@pytest.fixture
def fake(c_build: dict[str, Path], tmp_path: Path) -> Iterator[FakeDevice]:
    device = FakeDevice(c_build["fake_device"], str(tmp_path / "ttyFAKE0"))
    yield device
    device.unplug()
