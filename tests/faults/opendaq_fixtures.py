"""What the openDAQ rows of the fault matrix share: real servers, fake endpoints, and the leftovers check.

The servers are `tests/opendaq/server.py` processes (the openDAQ reference device plus a Python sine on
a wall-clock tick domain). Every process that creates an openDAQ Instance must run in the private
network namespace (`scripts/netns.sh`), this pytest process included.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from spectrobot_lerobot.dsp import render_spectrogram

OPENDAQ_TESTS = Path(__file__).resolve().parents[1] / "opendaq"
if str(OPENDAQ_TESTS) not in sys.path:
    sys.path.insert(0, str(OPENDAQ_TESTS))

from leftovers import native_threads, new_threads, open_fds, spectrobot_threads  # noqa: E402, F401  (the matrix imports them from here too)
from opendaq_netns import WRAPPER, in_private_netns  # noqa: E402
from opendaq_server import OpenDAQServer  # noqa: E402

__all__ = ["WRAPPER", "Endpoint", "Leftovers", "OpenDAQServer", "assert_shows_the_sine", "endpoint", "in_private_netns",
           "listening_sockets"]

#: SDK 3.40.3 leaks this many fds (epoll, eventfd, timerfd) per removed native-configuration device
SDK_FDS_LEAKED_PER_REMOVAL = 3
SETTLE_S = 1.0  # how long threads and fds may take to go after a disconnect (the house rule: a second)

#: Fake TCP endpoints, as child processes (their sockets are not this process's fds).
ENDPOINTS = {
    "silent": "while True: conns.append(s.accept()[0])",  # accepts, never answers
    "garbage": ("while True:\n    c = s.accept()[0]; conns.append(c)\n"  # answers, but not in openDAQ's protocol
                "    c.sendall(b'HTTP/1.1 400 Bad Request\\r\\n\\r\\n' * 64)"),
}


def assert_shows_the_sine(frame: np.ndarray, rate: float, frequency: float, amplitude: float = 1.0,
                          columns: int = 8, **window: float) -> None:
    """`frame`'s newest columns show the server's sine where the spectrogram definition puts it (within a
    row) at its level (within 3 grey levels): a frame of the stream, not merely some frame."""
    t = np.arange(int(rate * 0.5)) / rate
    ideal = render_spectrogram(amplitude * np.sin(2 * np.pi * frequency * t), rate, width=frame.shape[1], **window)
    got, want = (f[:, -columns:, 0].astype(np.float64).mean(axis=1) for f in (frame, ideal))
    assert abs(int(np.argmax(got)) - int(np.argmax(want))) <= 1, (np.argmax(got), np.argmax(want))
    assert abs(got.max() - want.max()) <= 3.0, (got.max(), want.max())
    assert 40 < want.max() < 215  # the sine sits inside the dB window: the check can tell a level


@dataclass
class Endpoint:
    process: subprocess.Popen[bytes]
    connection: str


@contextmanager
def endpoint(kind: str, port: int) -> Iterator[Endpoint]:
    """A TCP port on 127.0.0.1 that is not an openDAQ server (`kind`: silent or garbage)."""
    code = ("import socket, sys\ns = socket.socket(); s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)\n"
            f"s.bind(('127.0.0.1', {port})); s.listen(16); conns = []\nprint('READY', flush=True)\n{ENDPOINTS[kind]}\n")
    process = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE)
    try:
        assert process.stdout is not None and process.stdout.readline().strip() == b"READY"
        yield Endpoint(process, f"daq.nd://127.0.0.1:{port}")
    finally:
        process.kill()
        process.wait(5)
        assert process.stdout is not None
        process.stdout.close()




def listening_sockets() -> list[str]:
    """This process's TCP sockets in LISTEN state (local addresses)."""
    inodes = set()
    for fd in os.listdir("/proc/self/fd"):
        try:
            target = os.readlink(f"/proc/self/fd/{fd}")
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    found = []
    for table in ("/proc/self/net/tcp", "/proc/self/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            fields = line.split()
            if fields[3] == "0A" and fields[9] in inodes:  # 0A: TCP_LISTEN
                found.append(fields[1])
    return found


@dataclass
class Leftovers:
    """A snapshot before a case; `check()` after it asserts that nothing the case started is left:
    no registry entry, no spectrobot thread, no kept device, no listening socket, no native thread, and no
    fd beyond the SDK's own leak for the devices removed at the end."""

    threads: list[str]
    natives: int
    fds: int
    removals: int

    @classmethod
    def now(cls) -> Leftovers:
        from spectrobot_lerobot.sources.opendaq_pool import removed_devices

        return cls(spectrobot_threads(), native_threads(), open_fds(), removed_devices())

    def check(self) -> None:
        from spectrobot_lerobot.sources import open_sources
        from spectrobot_lerobot.sources.opendaq_pool import close_idle_devices, kept_devices, removed_devices

        assert open_sources() == {}, "a camera left its source open"
        assert all(users == 0 for users in kept_devices().values()), kept_devices()
        close_idle_devices()
        removed = removed_devices() - self.removals
        allowed = self.fds + SDK_FDS_LEAKED_PER_REMOVAL * removed
        deadline = time.monotonic() + SETTLE_S
        while time.monotonic() < deadline and (new_threads(self.threads) or open_fds() > allowed
                                               or native_threads() > self.natives):
            time.sleep(0.02)
        assert new_threads(self.threads) == []
        assert native_threads() <= self.natives, "openDAQ worker threads outlived the case"
        assert open_fds() <= allowed, (f"{open_fds() - self.fds} fds more than before the case; the SDK's "
                                       f"leak accounts for {allowed - self.fds} ({removed} devices removed)")
        assert listening_sockets() == []
