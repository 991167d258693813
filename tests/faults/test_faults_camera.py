"""The fault matrix, camera rows: what the camera does when its own lifecycle or its source goes wrong.

Every row states the fault, how it is injected and the exact outcome: the error type and message, the time
to notice, the lost count, and that nothing is left running (registry entries, spectrobot threads, fds).
The backend rows (openDAQ, Teensy) are in the files beside this one.
"""

from __future__ import annotations

import threading
import time
import traceback
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest
from leftovers import open_fds, own_threads  # noqa: E402

from spectrobot_lerobot import SpectrobotCamera, SpectrobotCameraConfig, frame_clock, render_spectrogram
from spectrobot_lerobot import camera as camera_module
from spectrobot_lerobot.errors import DeviceNotConnectedError, SourceConfigError, SourceLostError
from spectrobot_lerobot.sources import SimulatedSourceConfig, open_sources
from spectrobot_lerobot.sources.base import Source, Subscription
from spectrobot_lerobot.sources.simulated import SimulatedSignal


def assert_read_equals_the_offline_render(cam: SpectrobotCamera, width: int, channel: int = 0) -> None:
    """`cam.read()` of a simulated seed-0 source is the offline render of the samples it covers."""
    for _ in range(5):  # the frame read and the info of that frame (a newer one may land in between)
        frame = cam.read()
        with cam._cond:
            if cam._frame is frame:
                info = cam._info
                break
    else:
        pytest.fail("no read() frame stayed the newest long enough to be checked")
    first = cam._maker.engine.origin
    x = SimulatedSignal(0, 20_000).generate(channel, first, info.newest_index + 1 - first)
    np.testing.assert_array_equal(frame, render_spectrogram(x, 20_000.0, width=width))


class Injected(RuntimeError):
    """The failure a row injects."""


@dataclass(frozen=True)
class ConnectStep:
    name: str
    target: Any  # object whose attribute is replaced
    attribute: str


CONNECT_STEPS = [
    ConnectStep("open the device", Source, "open"),
    ConnectStep("subscribe", Source, "subscribe"),
    ConnectStep("check the rate", camera_module, "check_rate"),
    ConnectStep("make the frame maker", camera_module, "FrameMaker"),
    ConnectStep("join the frame clock", frame_clock, "join"),
    ConnectStep("wait for the first frame", SpectrobotCamera, "_wait_for_frame"),
    ConnectStep("wait for the history", SpectrobotCamera, "_wait_for_history"),
]


@pytest.mark.parametrize("step", CONNECT_STEPS, ids=[s.name for s in CONNECT_STEPS])
def test_connect_failing_at_any_step_leaves_nothing_behind(step, monkeypatch, clean):
    def fail(*args, **kwargs):
        raise Injected(f"injected at {step.name}")

    monkeypatch.setattr(step.target, step.attribute, fail)
    cam = SpectrobotCamera(SpectrobotCameraConfig(width=32))
    with pytest.raises(Injected, match=step.name):
        cam.connect()
    assert not cam.is_connected
    monkeypatch.undo()  # the same camera connects once the fault is gone
    cam.connect()
    cam.disconnect()


def test_a_failed_connect_on_a_shared_source_leaves_the_other_camera_streaming(monkeypatch, clean):
    first = SpectrobotCamera(SpectrobotCameraConfig(width=32))
    first.connect()
    try:
        monkeypatch.setattr(camera_module, "check_rate", lambda *a: (_ for _ in ()).throw(Injected("rate")))
        second = SpectrobotCamera(SpectrobotCameraConfig(source=SimulatedSourceConfig(channel=3), width=32))
        with pytest.raises(Injected):
            second.connect()
        assert open_sources() == {("simulated", "seed=0"): 1}
        assert sum(len(s) for s in first._source._subs.values()) == 1  # no orphan subscription
        assert_read_equals_the_offline_render(first, width=32)  # its stream goes on, sample for sample
    finally:
        first.disconnect()


def _kill_source(cam: SpectrobotCamera, message: str) -> None:
    def dead_poll():
        raise SourceLostError(message)

    cam._source._poll = dead_poll


def test_a_lost_device_is_raised_within_a_second_and_its_traceback_stays_bounded(clean):
    cam = SpectrobotCamera(SpectrobotCameraConfig(width=32))
    cam.connect()
    try:
        t0 = time.perf_counter()
        _kill_source(cam, "simulated seed=0: gone (injected)")
        while True:
            try:
                cam.read_latest()
            except SourceLostError:
                break
            assert time.perf_counter() - t0 < 1.0
            time.sleep(0.005)
        assert time.perf_counter() - t0 < 1.0
        depths = []
        for _ in range(300):  # a control loop polling a dead device for 10 s at 30 fps
            try:
                cam.read_latest()
            except SourceLostError as exc:
                depths.append(len(traceback.format_exception(exc)))
        assert max(depths) == min(depths) and max(depths) < 60  # not growing with every raise
    finally:
        cam.disconnect()


def test_async_read_during_an_outage_raises_instead_of_returning_the_frame_from_before(clean):
    cam = SpectrobotCamera(SpectrobotCameraConfig(width=32))
    cam.connect()
    try:
        cam.async_read(500)
        returned = cam.frame_info.frame
        deadline = time.monotonic() + 5
        while cam.frame_info.frame == returned:  # a frame nobody has read yet
            assert time.monotonic() < deadline, "no frame after the first"
            time.sleep(0.01)
        _kill_source(cam, "simulated seed=0: gone (injected)")
        while True:  # until the fault has reached the camera (read_latest consumes no frame); a loaded host
            try:  # may take longer than a fixed sleep
                cam.read_latest(max_age_ms=10_000)
            except SourceLostError:
                break
            assert time.monotonic() < deadline, "the fault never reached the camera"
            time.sleep(0.01)
        assert cam.frame_info.frame > returned  # the frame from before the outage is still unread
        with pytest.raises(SourceLostError, match="gone"):
            cam.async_read(500)
    finally:
        cam.disconnect()


def silence(cam: SpectrobotCamera) -> None:
    """The source stays connected but delivers nothing; returns once the frames already on their way are
    out (a block polled just before the swap can still make a frame a loaded host's tick publishes later)."""
    cam._source._poll = lambda: cam._source._stop.wait(0.01)
    for _ in range(50):
        try:
            cam.async_read(300)
        except TimeoutError:
            return
    pytest.fail("frames kept coming after the source went silent")


def test_disconnect_from_another_thread_ends_a_blocked_read_with_a_true_message(clean):
    cam = SpectrobotCamera(SpectrobotCameraConfig(width=32))
    cam.connect()
    silence(cam)  # read() would wait 1 s
    errors: list[BaseException] = []

    def reader():
        try:
            cam.read()
        except BaseException as exc:
            errors.append(exc)

    thread = threading.Thread(target=reader)
    thread.start()
    time.sleep(0.3)  # read() waits up to 1 s: it is blocked now
    t0 = time.perf_counter()
    cam.disconnect()
    thread.join(1.0)
    assert time.perf_counter() - t0 < 0.5
    assert len(errors) == 1 and isinstance(errors[0], DeviceNotConnectedError)
    assert "disconnected while a read waited" in str(errors[0])


def test_a_silent_device_times_out_read_latest_after_max_age(clean):
    cam = SpectrobotCamera(SpectrobotCameraConfig(width=32))
    cam.connect()
    try:
        silence(cam)
        time.sleep(0.05)
        with pytest.raises(TimeoutError, match="stopped delivering"):
            cam.read_latest(max_age_ms=300)
    finally:
        cam.disconnect()


def test_a_stalled_consumer_loses_exactly_the_dropped_samples_as_a_gap(clean):
    cam = SpectrobotCamera(SpectrobotCameraConfig(width=32))
    cam.connect()
    try:
        sub: Subscription = cam._sub
        tick = cam._tick
        frame_clock.leave(cam._fps, tick)  # the consumer stalls: nobody drains the subscription
        sub.max_samples = 4_000  # a small buffer so the stall overflows it in 0.5 s at 20 kS/s
        time.sleep(0.5)
        frame_clock.join(cam._fps, tick)
        time.sleep(0.2)
        assert sub.dropped_samples > 0
        assert cam.frame_info.lost_samples == sub.dropped_samples  # every dropped sample counted, none invented
    finally:
        cam.disconnect()


def test_two_cameras_asking_one_device_for_different_settings_get_a_config_error(clean):
    a = SpectrobotCamera(SpectrobotCameraConfig(width=32))
    a.connect()
    try:
        b = SpectrobotCamera(SpectrobotCameraConfig(source=SimulatedSourceConfig(sample_rate=40_000), width=32))
        with pytest.raises(SourceConfigError, match="already open with settings"):
            b.connect()
    finally:
        a.disconnect()


def test_a_slow_opening_device_does_not_block_other_devices(monkeypatch, clean):
    slow_open, original = threading.Event(), Source.open

    def open_slowly(self):
        if self.spec.address == "seed=7":
            slow_open.wait(2.0)
        original(self)

    monkeypatch.setattr(Source, "open", open_slowly)
    slow = SpectrobotCamera(SpectrobotCameraConfig(source=SimulatedSourceConfig(seed=7), width=32))
    opener = threading.Thread(target=slow.connect)
    opener.start()
    time.sleep(0.1)
    fast = SpectrobotCamera(SpectrobotCameraConfig(width=32))
    t0 = time.perf_counter()
    fast.connect()
    fast.disconnect()
    assert time.perf_counter() - t0 < 0.5  # not behind the other device's 2 s handshake
    slow_open.set()
    opener.join(3.0)
    slow.disconnect()


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_a_thousand_connect_disconnect_cycles_leak_nothing(clean):
    # 240 fps: a cycle waits ~4 ms for its first frame instead of 33 (the leak check is the same)
    cam = SpectrobotCamera(SpectrobotCameraConfig(width=16, height=16, n_fft=64, fps=240))
    threads, fds = own_threads(), open_fds()
    for _ in range(1000):
        cam.connect()
        assert cam.read_latest().shape == (16, 16, 3)
        cam.disconnect()
    assert own_threads() == threads and open_fds() == fds


def test_frames_still_equal_the_offline_render_under_a_cpu_burner():
    import subprocess
    import sys

    burners = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
    cam = SpectrobotCamera(SpectrobotCameraConfig(width=64))
    try:
        cam.connect()
        for _ in range(5):
            time.sleep(0.2)
            with cam._cond:
                frame, info = cam._frame, cam._info
            first = cam._maker.engine.origin
            x = SimulatedSignal(0, 20_000).generate(0, first, info.newest_index + 1 - first)
            np.testing.assert_array_equal(frame, render_spectrogram(x, 20_000.0, width=64))
        assert cam.frame_info.lost_samples == 0
    finally:
        if cam.is_connected:
            cam.disconnect()
        for b in burners:
            b.kill()
            b.wait()
