"""One lock for starting processes beside the tests (the session lane's jobs, tests/conftest.py).

A process being started holds a copy of every fd of this one, from its fork until it execs: for that moment
the fd count is off by its pipes and files, and a serial port's exclusive lock is held twice. A check that
counts fds takes the lock, so it never counts in the middle of a start."""

from __future__ import annotations

import threading

SPAWNING = threading.Lock()
