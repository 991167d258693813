"""Test helpers for the Teensy backend: the fake device on a real pty, and its sample pattern."""

from __future__ import annotations

import os
import signal
import subprocess
import tty
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

FIRMWARE = Path(__file__).resolve().parents[2] / "firmware" / "teensy41_ads8688"
C_SOURCES = [FIRMWARE / "spectrobot_frame.c"]
C_FLAGS = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror"]
TEST_RING_SLOTS = 16  # a small device ring, so that a short stall overflows it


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
    summaries: list[dict[str, int]] = field(default_factory=list)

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

    def unplug(self, timeout: float = 5.0) -> dict[str, int]:
        """Stops the device (SIGTERM; it closes its end) and returns its counters."""
        summary: dict[str, int] = {}
        if self.proc is not None:
            if self.proc.poll() is None:
                self.proc.send_signal(signal.SIGTERM)
            out, err = self.proc.communicate(timeout=timeout)
            summary = {k: int(v) for k, v in (item.split("=") for item in out.split())}
            self.summaries.append(summary)
            self.proc = None
        if self.slave_fd is not None:
            os.close(self.slave_fd)
            self.slave_fd = None
        return summary

    def wait_exit(self, timeout: float = 10.0) -> None:
        assert self.proc is not None
        self.proc.wait(timeout=timeout)
