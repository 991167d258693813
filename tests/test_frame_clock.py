"""The shared frame clock: a tick that raises is logged once while it lasts, and its error reaches the reader."""

from __future__ import annotations

import logging
import threading
import time

import pytest

from spectrobot_lerobot import frame_clock


def test_a_broken_tick_is_logged_once_handed_on_every_time_and_does_not_stop_the_others(caplog):
    errors: list[Exception] = []
    good = threading.Event()
    state = {"broken": True}

    def broken() -> None:
        if state["broken"]:
            raise ZeroDivisionError("a bug")

    caplog.set_level(logging.ERROR, logger=frame_clock.__name__)
    frame_clock.join(200.0, broken, errors.append)
    frame_clock.join(200.0, good.set)
    try:
        deadline = time.monotonic() + 10
        while len(errors) < 10:
            assert time.monotonic() < deadline, len(errors)
            time.sleep(0.01)
        assert good.is_set()  # the other member ticks on
        said = [r for r in caplog.records if "frame tick failed" in r.getMessage()]
        assert len(said) == 1 and "ZeroDivisionError: a bug" in said[0].getMessage() and said[0].exc_info
        assert all(isinstance(e, ZeroDivisionError) for e in errors)
        state["broken"] = False  # it recovers: a later failure is said again
        time.sleep(0.05)
        state["broken"] = True
        count = len(errors)
        while len(errors) < count + 3:
            assert time.monotonic() < deadline
            time.sleep(0.01)
        assert len([r for r in caplog.records if "frame tick failed" in r.getMessage()]) == 2
    finally:
        frame_clock.leave(200.0, broken)
        frame_clock.leave(200.0, good.set)
    assert not [t for t in threading.enumerate() if t.name.startswith("spectrobot-frames-200")]


def test_a_cameras_broken_tick_raises_to_its_reader(caplog):
    from spectrobot_lerobot import SpectrobotCamera, SpectrobotCameraConfig

    cam = SpectrobotCamera(SpectrobotCameraConfig(width=16, height=16, n_fft=64))
    cam.connect(warmup=False)
    try:
        def broken(*args, **kwargs) -> None:
            raise RuntimeError("the frame maker broke")

        cam._maker.push = broken  # a bug inside the tick (a real part replaced by a failing one)
        with pytest.raises(RuntimeError, match="the frame maker broke"):
            for _ in range(100):
                cam.read_latest(max_age_ms=5_000)
                time.sleep(0.02)
    finally:
        cam.disconnect()
    assert len([r for r in caplog.records if "frame tick failed" in r.getMessage()]) == 1
