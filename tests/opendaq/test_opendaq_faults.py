"""Errors and faults against a real openDAQ server: each a clear error in time, nothing hangs."""

from __future__ import annotations

import os
import threading
import time

import pytest

from spectrobot_lerobot.camera import SpectrobotCamera
from spectrobot_lerobot.config import SpectrobotCameraConfig
from spectrobot_lerobot.errors import SourceConfigError, SourceConnectionError, SourceLostError
from spectrobot_lerobot.sources.base import open_sources

pytestmark = pytest.mark.timeout(60, method="thread")  # a hang inside the SDK holds the GIL


def camera(connection: str, channel: str = "PySine", rate: float = 20_000.0, **extra) -> SpectrobotCamera:
    return SpectrobotCamera(SpectrobotCameraConfig(source="opendaq", connection=connection, channel=channel,
                                                   sample_rate=rate, n_fft=512, db_min=-70, db_max=40, **extra))


def connect_error(cam: SpectrobotCamera) -> tuple[BaseException, float]:
    start = time.monotonic()
    with pytest.raises(Exception) as caught:
        cam.connect()
    return caught.value, time.monotonic() - start


def test_a_server_that_is_not_running_is_a_connection_error_within_2_s(private_netns):
    error, took = connect_error(camera("daq.nd://127.0.0.1:7499"))
    assert isinstance(error, SourceConnectionError) and "daq.nd://127.0.0.1:7499" in str(error)
    assert took < 2.0
    assert open_sources() == {}


def test_an_unknown_prefix_lists_the_prefixes_openDAQ_understands(private_netns):
    error, took = connect_error(camera("daq.nope://127.0.0.1"))
    assert isinstance(error, SourceConnectionError) and "daq.nd://" in str(error) and took < 2.0


@pytest.mark.parametrize(("extra", "needles"), [
    ({"channel": "AI7"}, ["channel='AI7'", "'PySine'", "'AI0'", "'AI1'"]),
    ({"channel": "AI0", "channel_properties": {"Waveform": "Triangle"}}, ["'Triangle'", "'Sine'", "'Rect'"]),
    ({"channel": "AI0", "channel_properties": {"Wavefrom": 0}}, ["'Wavefrom'", "'Waveform'", "'Frequency'"]),
    ({"channel": "AI0", "channel_properties": {"Amplitude": 99.0}}, ["Amplitude=99", "0 .. 10"]),
    ({"channel": "AI0", "device_properties": {"GlobalSampleRate": 5e6}}, ["GlobalSampleRate", "1e+06"]),
    ({"channel": "AI0", "device_properties": {"NoSuchRate": 1}}, ["'NoSuchRate'", "GlobalSampleRate"]),
    ({"channel": "PySine", "rate": 25_000.0}, ["sample_rate=25000", "20000 S/s"]),
])
def test_bad_settings_are_clear_errors_within_2_s(fresh_server, extra, needles):
    error, took = connect_error(camera(fresh_server.connection, **extra))
    assert isinstance(error, SourceConfigError), repr(error)
    for needle in needles:
        assert needle in str(error)
    assert took < 2.0
    assert open_sources() == {}


def test_killing_the_server_raises_within_1_s_and_a_restart_resumes_with_the_gap_counted(fresh_server):
    cam = camera(fresh_server.connection)
    cam.connect()
    try:
        time.sleep(0.3)
        cam.read_latest()
        fresh_server.kill()
        killed = time.monotonic()
        with pytest.raises(SourceLostError, match=fresh_server.connection):
            while time.monotonic() - killed < 3.0:
                cam.read_latest(max_age_ms=10_000)
                time.sleep(0.01)
        assert time.monotonic() - killed < 1.0
        time.sleep(0.5)
        fresh_server.start()
        before = cam.frame_info.frame
        deadline = time.monotonic() + 15.0
        while time.monotonic() < deadline:
            try:
                cam.read_latest(max_age_ms=10_000)
                if cam.frame_info.frame > before + 3:
                    break
            except SourceLostError:
                pass
            time.sleep(0.05)
        cam.read_latest(max_age_ms=500)
        assert cam.frame_info.lost_samples > 20_000 * 0.5  # at least the half second it was down
    finally:
        cam.disconnect()


def native_threads() -> int:
    return len(os.listdir("/proc/self/task"))


def test_stopping_the_client_ends_every_thread_within_1_s(fresh_server):
    def cycle() -> None:
        cam = camera(fresh_server.connection)
        cam.connect()
        time.sleep(0.2)
        cam.read_latest()
        cam.disconnect()

    cycle()  # the first use loads openDAQ's modules and its process-wide workers
    time.sleep(0.5)
    python_before, native_before = set(threading.enumerate()), native_threads()
    cycle()
    stopped = time.monotonic()
    while time.monotonic() - stopped < 1.0:
        if set(threading.enumerate()) <= python_before and native_threads() <= native_before:
            break
        time.sleep(0.02)
    assert set(threading.enumerate()) <= python_before
    assert native_threads() <= native_before
    assert open_sources() == {}
