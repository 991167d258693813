"""The fault matrix (tests/faults/): one suite, a file per part (camera, openDAQ, Teensy), every row a fault
with its exact expected outcome."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from leftovers import assert_nothing_left, open_fds, spectrobot_threads


@pytest.fixture
def clean() -> Iterator[None]:
    """The test left no source, spectrobot thread or fd behind. Request it first: the fake devices (`plug`)
    are then unplugged before it checks. (The openDAQ rows have their own, which also counts native threads.)"""
    threads, fds = spectrobot_threads(), open_fds()
    yield
    assert_nothing_left(threads, fds)
