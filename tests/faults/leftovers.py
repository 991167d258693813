"""What "nothing left behind" means for the fault matrix: spectrobot threads, fds and native threads."""

from __future__ import annotations

import os
import threading
import time
from collections import Counter

from spawning import SPAWNING

from spectrobot_lerobot.sources import open_sources


def spectrobot_threads() -> list[str]:
    return sorted(t.name for t in threading.enumerate() if t.name.startswith("spectrobot"))


def new_threads(before: list[str]) -> list[str]:
    """Spectrobot threads running now that were not running before (one that ended since is no leak)."""
    return sorted((Counter(spectrobot_threads()) - Counter(before)).elements())


def _lane_threads() -> list[threading.Thread]:
    """The session lane's threads (tests/conftest.py): they end when their jobs do, whatever test runs then."""
    return [t for t in threading.enumerate() if t.name.startswith("pytest-lane")]


def own_threads() -> int:
    """Threads of this process but the session lane's."""
    return threading.active_count() - len(_lane_threads())


def open_fds() -> int:
    """This process's fds, never counted while a lane job starts (its files and pipes are open for that moment)."""
    with SPAWNING:
        return len(os.listdir("/proc/self/fd"))


def native_threads() -> int:
    """Native threads of this process (openDAQ's C++ workers included) but the session lane's."""
    lane = {str(t.native_id) for t in _lane_threads()}
    return len(set(os.listdir("/proc/self/task")) - lane)


def assert_nothing_left(threads: list[str], fds: int) -> None:
    """No source, no spectrobot thread that was not there before the test (threads get 2 s to end), and no fd
    more or fewer than before. Exactly as many fds: one leaked and another closed must not pass as none leaked."""
    deadline = time.monotonic() + 2.0
    while new_threads(threads) and time.monotonic() < deadline:
        time.sleep(0.02)
    assert open_sources() == {}
    assert new_threads(threads) == []
    assert open_fds() == fds
