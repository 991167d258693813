"""SpectrobotCamera on the simulated source: LeRobot's camera contract and the one-spectrogram rule."""

from __future__ import annotations

import logging
import re
import threading
import time
from dataclasses import dataclass

import numpy as np
import pytest

from spectrobot_lerobot import SpectrobotCamera, SpectrobotCameraConfig, render_spectrogram
from spectrobot_lerobot.config import camera_config
from spectrobot_lerobot.errors import DeviceAlreadyConnectedError, DeviceNotConnectedError, SourceLostError
from spectrobot_lerobot.sources import SimulatedSourceConfig, SourceConfig, SourceSpec, open_sources
from spectrobot_lerobot.sources.simulated import SimulatedSignal, SimulatedSource


@pytest.fixture
def camera():
    cam = SpectrobotCamera(SpectrobotCameraConfig())
    yield cam
    if cam.is_connected:
        cam.disconnect()


def test_connect_is_fast_and_frames_have_the_camera_shape(camera):
    t0 = time.perf_counter()
    camera.connect()
    assert time.perf_counter() - t0 < 1.0
    frame = camera.read_latest()
    assert frame.shape == (224, 224, 3) and frame.dtype == np.uint8
    assert (frame[:, :, 0] == frame[:, :, 1]).all() and (frame[:, :, 0] == frame[:, :, 2]).all()


def test_read_async_read_and_read_latest_semantics(camera):
    camera.connect()
    first = camera.frame_info.frame
    camera.read()
    assert camera.frame_info.frame > first
    camera.async_read(timeout_ms=500)
    before = camera.frame_info.frame
    camera.async_read(timeout_ms=500)  # the previous one was consumed: waits for a newer frame
    assert camera.frame_info.frame > before
    time.sleep(0.3)
    assert camera.read_latest() is camera.read_latest()  # peeking does not consume or wait


def test_frames_are_produced_at_fps_and_scroll(camera):
    camera.connect()
    a = camera.frame_info
    time.sleep(1.0)
    b = camera.frame_info
    assert 20 <= b.frame - a.frame <= 32
    assert b.newest_index - a.newest_index == pytest.approx(20_000, rel=0.15)
    assert b.lost_samples == 0


def test_camera_frame_equals_offline_render_of_the_same_samples(camera):
    camera.connect()
    time.sleep(3.2)  # a full 2.9 s history
    with camera._cond:  # frame and its info are published together
        frame, info = camera._frame, camera._info
    first = camera._maker.engine.origin  # the history before connect() came with the first frame
    x = SimulatedSignal(0, 20_000).generate(0, first, info.newest_index + 1 - first)
    np.testing.assert_array_equal(frame, render_spectrogram(x, 20_000.0))
    assert frame[:, :, 0].max(axis=0).min() > 0  # full history: no black column


def test_state_errors_are_lerobots(camera):
    with pytest.raises(DeviceNotConnectedError):
        camera.read_latest()
    with pytest.raises(DeviceNotConnectedError):
        camera.disconnect()
    camera.connect()
    with pytest.raises(DeviceAlreadyConnectedError):
        camera.connect()


def test_disconnect_stops_every_thread_within_a_second_and_reconnects(camera):
    for _ in range(2):
        camera.connect()
        camera.read()
        t0 = time.perf_counter()
        camera.disconnect()
        assert time.perf_counter() - t0 < 1.0
        assert not [t for t in threading.enumerate() if t.name.startswith("spectrobot") or "SpectrobotCamera" in t.name]
        assert open_sources() == {}


def test_two_cameras_on_one_device_share_the_connection():
    a = SpectrobotCamera(SpectrobotCameraConfig(source=SimulatedSourceConfig(channel=0)))
    b = SpectrobotCamera(SpectrobotCameraConfig(source=SimulatedSourceConfig(channel=5)))
    a.connect()
    b.connect()
    try:
        assert open_sources() == {("simulated", "seed=0"): 2}
        time.sleep(0.5)
        assert not np.array_equal(a.read_latest(), b.read_latest())
    finally:
        a.disconnect()
        assert open_sources() == {("simulated", "seed=0"): 1}
        b.disconnect()


def test_a_failing_source_is_reported_by_read_latest_within_a_second(camera):
    camera.connect()
    lost = SourceLostError("simulated seed=0: gone (test)")
    source = camera._source
    original = source._poll

    def dead_poll():
        raise lost

    source._poll = dead_poll  # the device vanishes: the reader raises on every poll
    t0 = time.perf_counter()
    with pytest.raises(SourceLostError, match="gone"):
        while time.perf_counter() - t0 < 2.0:
            camera.read_latest()
            time.sleep(0.01)
    assert time.perf_counter() - t0 < 1.0
    source._poll = original  # it comes back: frames resume
    time.sleep(0.3)
    camera.read_latest()


def test_a_silent_source_makes_read_latest_time_out(camera):
    camera.connect()
    source = camera._source
    source._poll = lambda: source._stop.wait(0.01)  # stays connected but delivers nothing
    time.sleep(0.7)
    with pytest.raises(TimeoutError, match="stopped delivering"):
        camera.read_latest(max_age_ms=500)


def test_a_stuck_reader_thread_is_not_blamed_on_the_device(camera):
    camera.connect()
    source = camera._source
    source._poll = lambda: source._stop.wait(1.5)  # one read that does not return: starved, or blocked
    time.sleep(0.7)
    with pytest.raises(TimeoutError, match="reader thread has not finished a read for [0-9]+ ms: it is starved"):
        camera.read_latest(max_age_ms=500)


def test_a_starved_frame_clock_is_not_blamed_on_the_device(camera):
    from spectrobot_lerobot import frame_clock

    camera.connect()
    frame_clock.leave(camera._fps, camera._tick)  # the clock does not run this camera: as on a starved host
    try:
        time.sleep(0.7)
        with pytest.raises(TimeoutError, match="frame clock has not run for [0-9]+ ms: this process is starved"):
            camera.read_latest(max_age_ms=500)
    finally:
        frame_clock.join(camera._fps, camera._tick)
    time.sleep(0.2)
    camera.read_latest()  # the clock runs again: frames are fresh


def test_find_cameras_lists_the_simulated_channels():
    found = SpectrobotCamera.find_cameras()
    sims = [f for f in found if f["source"] == "simulated"]
    assert len(sims) == 8 and all(camera_config(f["config"]).source.channel == i for i, f in enumerate(sims))


def test_contiguous_blocks_are_joined_and_gaps_and_other_keys_kept():
    from spectrobot_lerobot.sources.base import contiguous_runs

    data = np.arange(40, dtype=float)
    blocks = [(0, "a", data[0:10]), (10, "a", data[10:15]), (20, "a", data[20:30]),  # samples 15..19 lost
              (30, "b", data[30:40])]  # continues the index, another channel set
    runs = contiguous_runs(blocks)
    assert [(first, key) for first, key, _ in runs] == [(0, "a"), (20, "a"), (30, "b")]
    np.testing.assert_array_equal(runs[0][2], data[:15])
    np.testing.assert_array_equal(runs[1][2], data[20:30])


def clock_threads() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name.startswith("spectrobot-frames-")]


def test_cameras_of_one_frame_rate_share_one_clock_thread_which_stops_with_the_last():
    a = SpectrobotCamera(SpectrobotCameraConfig(source=SimulatedSourceConfig(channel=0)))
    b = SpectrobotCamera(SpectrobotCameraConfig(source=SimulatedSourceConfig(channel=1)))
    a.connect()
    b.connect()
    try:
        assert len(clock_threads()) == 1
        a.disconnect()
        assert len(clock_threads()) == 1 and b.read() is not None  # b still gets frames
    finally:
        if a.is_connected:
            a.disconnect()
        b.disconnect()
    assert clock_threads() == []


def test_a_failing_tick_does_not_stop_the_other_cameras_frames():
    from spectrobot_lerobot import frame_clock

    calls: list[int] = []

    def broken() -> None:
        raise RuntimeError("a bug in one camera")

    def good() -> None:
        calls.append(1)

    frame_clock.join(50.0, broken)
    frame_clock.join(50.0, good)
    time.sleep(0.3)
    frame_clock.leave(50.0, broken)
    frame_clock.leave(50.0, good)
    assert len(calls) >= 10 and clock_threads() == []


def test_the_first_frame_shows_a_full_history_at_once_when_the_source_has_it(camera):
    t0 = time.perf_counter()
    camera.connect()
    assert time.perf_counter() - t0 < 1.0
    first = camera.read_latest()
    assert (first[:, :, 0].max(axis=0) > 0).all()  # no black column: the sensor "was running" before
    assert camera.frame_info.columns >= 224


class _NoPastSource(SimulatedSource):
    """A device that cannot hand over samples from before the subscription (most hardware)."""

    def _history_blocks(self, key, samples):
        return []

    @classmethod
    def find(cls):
        return []


@SourceConfig.register_subclass("test_no_past")
@dataclass(kw_only=True)
class _NoPastConfig(SimulatedSourceConfig):
    @classmethod
    def source_class(cls):
        return _NoPastSource

    def spec(self) -> SourceSpec:
        return SourceSpec("test_no_past", f"seed={self.seed}", super().spec().options)


def test_without_a_past_connect_waits_for_a_full_history_and_says_so(caplog):
    config = SpectrobotCameraConfig(source=_NoPastConfig(), width=48)  # history 0.63 s at n_fft 512
    cam = SpectrobotCamera(config)
    try:
        with caplog.at_level(logging.INFO, logger="spectrobot_lerobot.camera"):
            t0 = time.perf_counter()
            cam.connect()
            waited = time.perf_counter() - t0
        said = re.search(r"waiting (\d\.\d) s for a full 0\.63 s image history", caplog.text)
        assert said, caplog.text
        # what was still missing when connect() began to wait: the whole 0.63 s less what arrived before
        # (a few columns more on a loaded host), and connect() waited that long
        assert 0.3 <= float(said[1]) <= 0.6
        assert float(said[1]) - 0.05 < waited < 1.5
        assert (cam.read_latest()[:, :, 0].max(axis=0) > 0).all()
        cam.disconnect()
        t0 = time.perf_counter()
        cam.connect(warmup=False)  # LeRobot's warmup=False: the first frame as soon as there is one
        assert time.perf_counter() - t0 < 0.3
        assert (cam.read_latest()[:, :, 0].max(axis=0) == 0).any()  # still filling: black columns
    finally:
        if cam.is_connected:
            cam.disconnect()


@pytest.mark.parametrize("fps", [1, 2, 5])
def test_slow_frame_rates_connect_every_time(fps):
    cam = SpectrobotCamera(SpectrobotCameraConfig(fps=fps, width=32))
    for _ in range(3):
        cam.connect()
        assert cam.read_latest().shape == (224, 32, 3)
        cam.disconnect()
