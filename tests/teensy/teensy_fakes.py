"""Test helpers for the Teensy backend: the fake device (built from the firmware's portable C) on a real
pty, its sample pattern, and checks of what a subscription received. Used by tests/teensy and by the
fault matrix (tests/faults/test_faults_teensy.py)."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import time
import tty
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from spectrobot_lerobot.sources import SampleBlock, Subscription
from spectrobot_lerobot.sources import teensy_protocol as tp

FIRMWARE = Path(__file__).resolve().parents[2] / "firmware" / "teensy41_ads8688"
C_SOURCES = [FIRMWARE / "spectrobot_frame.c"]
C_FLAGS = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror"]
TEST_RING_SLOTS = 16  # the library's ring in the portable-C tests: a few scans fill it


def compiler() -> str | None:
    return os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")


def _flags(ring_slots: int | None) -> list[str]:
    return [*C_FLAGS, *([f"-DSB_RING_SLOTS={ring_slots}"] if ring_slots is not None else [])]


def build_fake_device(out: Path, cc: str, ring_slots: int | None = None) -> Path:
    """The fake device, warning-free; `ring_slots` None keeps the firmware's own ring (256 frames: 0.5 s at
    20 kS/s), as a real Teensy has. A ring of 16 frames (32 ms) overflowed whenever a busy 2-core test host
    left the reader without the CPU that long (a genuine overflow, counted on both sides, failing the
    tests that expect a stream without loss)."""
    fake = out / "fake_device"
    subprocess.run([cc, *_flags(ring_slots), "-o", str(fake), str(FIRMWARE / "host" / "fake_device.c"),
                    *map(str, C_SOURCES)], check=True)
    return fake


def build(out: Path, cc: str) -> dict[str, Path]:
    """The fake device (the firmware's ring) and a shared library of spectrobot_frame.c (the test ring), both
    warning-free."""
    lib = out / "libspectrobot_frame.so"
    subprocess.run([cc, *_flags(TEST_RING_SLOTS), "-shared", "-fPIC", "-o", str(lib), *map(str, C_SOURCES)],
                   check=True)
    return {"fake_device": build_fake_device(out, cc), "lib": lib}


def expected_codes(channel: int, scans: np.ndarray) -> np.ndarray:
    """The fake device's sample of `channel` at device scan index `scans` (see fake_device.c)."""
    return ((scans.astype(np.int64) * 40503 + channel * 7919) & 0xFFFF).astype(np.uint16)


@dataclass
class FakeDevice:
    """One fake Teensy on a pty; `port` is a stable symlink, re-pointed on replug like a udev name."""

    binary: Path
    port: str
    proc: subprocess.Popen | None = None
    slave_fd: int | None = None
    summaries: list[dict[str, Any]] = field(default_factory=list)

    def plug(self, *args: str) -> FakeDevice:
        master, slave = os.openpty()
        tty.setraw(slave)  # no echo, no newline translation, before any byte flows
        link = Path(self.port)
        link.unlink(missing_ok=True)
        link.symlink_to(os.ttyname(slave))
        self.proc = subprocess.Popen([str(self.binary), "--fd", str(master), *args], pass_fds=(master,),
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        os.close(master)  # the child holds the only copy: its exit closes the pty like an unplug
        self.slave_fd = slave  # ours keeps writes from failing before the host opens the port
        return self

    def unplug(self, timeout: float = 5.0) -> dict[str, Any]:
        """Stops the device (SIGTERM; it closes its end) and returns its counters (fake_device.c's summary:
        totals over the host's streams, and stream_ends, the list of their end indices)."""
        summary: dict[str, Any] = {}
        if self.proc is not None:
            if self.proc.poll() is None:
                self.proc.send_signal(signal.SIGCONT)  # a frozen (SIGSTOP) device must run to see SIGTERM
                self.proc.send_signal(signal.SIGTERM)
            out, err = self.proc.communicate(timeout=timeout)
            for key, value in (item.split("=") for item in out.split()):
                summary[key] = [int(v) for v in value.split(",") if v] if key == "stream_ends" else int(value)
            self.summaries.append(summary)
            self.proc = None
        if self.slave_fd is not None:
            os.close(self.slave_fd)
            self.slave_fd = None
        return summary

    def wait_exit(self, timeout: float = 10.0) -> None:
        assert self.proc is not None
        self.proc.wait(timeout=timeout)


def collect(sub: Subscription, until_index: int, timeout: float = 10.0) -> list[SampleBlock]:
    """Blocks until one ends at or past `until_index`."""
    blocks: list[SampleBlock] = []
    deadline = time.monotonic() + timeout
    while not blocks or blocks[-1].end_index < until_index:
        assert time.monotonic() < deadline, f"no sample {until_index} within {timeout} s"
        blocks += sub.read(timeout=0.1)
    return blocks


def indices(blocks: list[SampleBlock]) -> np.ndarray:
    return np.concatenate([np.arange(b.first_index, b.end_index) for b in blocks])


def values(blocks: list[SampleBlock]) -> np.ndarray:
    return np.concatenate([b.data for b in blocks])


def assert_exact(blocks: list[SampleBlock], channel: int, code: int, device_offset: int = 0) -> None:
    """Every sample is the volts of the code the device sent at that scan: nothing invented or misplaced."""
    idx = indices(blocks)
    np.testing.assert_array_equal(values(blocks), tp.codes_to_volts(expected_codes(channel, idx - device_offset), code))
