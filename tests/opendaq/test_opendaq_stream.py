"""Streaming from a real openDAQ server: frequency axis, brightness, gaps, descriptor changes, sharing."""

from __future__ import annotations

import time
from itertools import pairwise

import numpy as np
import pytest

from spectrobot_lerobot.camera import SpectrobotCamera, found_camera
from spectrobot_lerobot.config import SpectrobotCameraConfig, camera_config
from spectrobot_lerobot.dsp import render_spectrogram
from spectrobot_lerobot.errors import StreamFormatError
from spectrobot_lerobot.sources import OpenDAQSourceConfig
from spectrobot_lerobot.sources.base import acquire_source, open_sources, release_source
from spectrobot_lerobot.sources.opendaq import OpenDAQSource

pytestmark = pytest.mark.timeout(60, method="thread")  # a hang inside the SDK holds the GIL
WINDOW = {"n_fft": 512, "db_min": -70.0, "db_max": 40.0}
COLUMNS = 8  # newest columns averaged when locating the sine


def camera(server, channel: str, rate: float, **source) -> SpectrobotCamera:
    return SpectrobotCamera(SpectrobotCameraConfig(
        source=OpenDAQSourceConfig(connection=server.connection, channel=channel, sample_rate=rate, **source),
        **WINDOW))


def open_channel(server, channel: str = "PySine", rate: float = 20_000.0, **source):
    """(source, subscription) on one signal, straight from the shared registry, as a camera opens it."""
    config = OpenDAQSourceConfig(connection=server.connection, channel=channel, sample_rate=rate, **source)
    opened = acquire_source(config.spec(), OpenDAQSource)
    try:
        return opened, opened.subscribe(config.channel, config.channel_options())
    except BaseException:
        release_source(opened)
        raise


def newest_profile(image: np.ndarray) -> np.ndarray:
    """Mean brightness per row over the newest columns (row 0: highest frequency)."""
    return image[:, -COLUMNS:, 0].astype(np.float64).mean(axis=1)


def ideal_profile(rate: float, frequency: float, amplitude: float) -> np.ndarray:
    """What the spectrogram definition says a perfect sine looks like."""
    t = np.arange(int(rate * 0.5)) / rate
    return newest_profile(render_spectrogram(amplitude * np.sin(2 * np.pi * frequency * t), rate, **WINDOW))


def wait_for_columns(cam: SpectrobotCamera, rate: float) -> np.ndarray:
    """A frame whose newest COLUMNS columns hold real samples."""
    time.sleep((WINDOW["n_fft"] + COLUMNS * WINDOW["n_fft"] / 2) / rate + 0.3)
    return cam.read_latest(max_age_ms=500)


@pytest.mark.parametrize(("fixture", "rate", "channel", "frequency", "amplitude"), [
    ("server_20k", 20_000.0, "PySine", 3_000.0, 1.0),
    ("server_20k", 20_000.0, "AI0", 2_000.0, 0.1),
    ("server_200k", 200_000.0, "PySine", 61_000.0, 1.0),
    ("server_200k", 200_000.0, "AI0", 9_000.0, 1.0),
])
def test_sine_lands_on_its_row_with_the_brightness_of_the_db_window(request, fixture, rate, channel, frequency,
                                                                    amplitude):
    cam = camera(request.getfixturevalue(fixture), channel, rate)
    cam.connect(warmup=False)  # the newest columns are what is checked: no full image history needed
    try:
        image = wait_for_columns(cam, rate)
    finally:
        cam.disconnect()
    assert image.shape == (224, 224, 3) and image.dtype == np.uint8
    got, want = newest_profile(image), ideal_profile(rate, frequency, amplitude)
    assert abs(int(np.argmax(got)) - int(np.argmax(want))) <= 1
    # brightness: the peak's dB value on the fixed window, as for an ideal sine of that amplitude
    assert abs(got.max() - want.max()) <= 3.0
    assert 40 < want.max() < 215  # the test sine sits inside the window, not clipped


def test_ten_times_the_amplitude_is_twenty_db_brighter(server_20k):
    """PySine (1.0) and AI0 (0.1): the peaks differ by 20 dB = 20 * 255 / 110 pixel levels."""
    loud = camera(server_20k, "PySine", 20_000.0)
    quiet = camera(server_20k, "AI0", 20_000.0, channel_properties={"Frequency": 3000.0})
    loud.connect(warmup=False)
    quiet.connect(warmup=False)
    try:
        time.sleep(0.6)  # more than the newest COLUMNS take (wait_for_columns)
        a, b = newest_profile(loud.read_latest()), newest_profile(quiet.read_latest())
    finally:
        quiet.disconnect()
        loud.disconnect()
        # put the reference channel back for the other tests of this module
        source, _ = open_channel(server_20k, "AI0", channel_properties={"Frequency": 2000.0})
        release_source(source)
    assert abs(int(np.argmax(a)) - int(np.argmax(b))) <= 1
    assert abs((a.max() - b.max()) - 20 * 255 / 110) <= 3.0


def test_two_cameras_on_one_device_share_one_connection(server_20k):
    first, second = camera(server_20k, "PySine", 20_000.0), camera(server_20k, "AI1", 20_000.0)
    first.connect(warmup=False)
    second.connect(warmup=False)
    try:
        assert open_sources() == {("opendaq", server_20k.connection): 2}
        time.sleep(0.3)
        first.read_latest()
        second.read_latest()
        assert first.frame_info.newest_index > 0 and second.frame_info.newest_index > 0
    finally:
        first.disconnect()
        second.disconnect()
    assert open_sources() == {}


def test_indices_follow_the_ticks_and_a_gap_is_counted(fresh_server):
    source, sub = open_channel(fresh_server)
    try:
        blocks = collect(sub, 0.3)
        assert contiguous(blocks)
        fresh_server.command("gap 1234")
        blocks += collect(sub, 0.5)  # the gap may fall between the two collections
        jumps = [b.first_index - a.end_index for a, b in pairwise(blocks)]
        assert sorted(j for j in jumps if j) == [1234]
        assert source.lost_samples() == 1234
        # device time is the tick clock: one sample period per index step
        a, b = blocks[0], blocks[-1]
        assert b.device_time - a.device_time == pytest.approx((b.first_index - a.first_index) / 20_000.0, abs=1e-6)
    finally:
        release_source(source)


def test_the_gap_is_drawn_black_and_counted_by_the_camera(fresh_server):
    cam = camera(fresh_server, "PySine", 20_000.0)
    cam.connect()
    try:
        time.sleep(0.3)
        fresh_server.command("gap 20000")  # one second of samples never arrives
        time.sleep(0.5)
        image = cam.read_latest()
        assert cam.frame_info.lost_samples == 20_000
        dark = np.flatnonzero(image[:, :, 0].max(axis=0) == 0)
        assert len(dark) >= 20_000 // 256 - 2  # the gap's columns are black
    finally:
        cam.disconnect()


def test_a_rate_change_mid_stream_is_an_error_not_a_mixed_image(fresh_server):
    source, sub = open_channel(fresh_server)
    try:
        collect(sub, 0.2)
        fresh_server.command("rate 40000")
        with pytest.raises(StreamFormatError, match="40000 S/s"):
            collect(sub, 2.0)
        fresh_server.command("rate 20000")  # back at the configured rate: samples flow again
        deadline = time.monotonic() + 3.0
        while not (blocks := safe_collect(sub, 0.1)) and time.monotonic() < deadline:
            pass
        assert blocks and all(b.sample_rate == 20_000.0 for b in blocks)
    finally:
        release_source(source)


def test_a_unit_change_is_noticed(fresh_server):
    source, _ = open_channel(fresh_server)
    try:
        fresh_server.command("unit g")
        deadline = time.monotonic() + 2.0
        while source._channels[next(iter(source._channels))].unit != "g" and time.monotonic() < deadline:
            time.sleep(0.05)
        assert source._channels[next(iter(source._channels))].unit == "g"
    finally:
        release_source(source)


def test_find_lists_the_servers_signals_with_ready_configs(server_20k):
    connection = server_20k.connection
    found = OpenDAQSource.find(connections=[connection])
    by_channel = {f["channel"]: f for f in found if f["connection"] == connection}
    assert {"PySine", "AI0", "AI1"} <= set(by_channel)
    config = found_camera("opendaq", by_channel["PySine"])["config"]
    assert config == {"type": "spectrobot", "source": {"type": "opendaq", "connection": connection,
                                                       "channel": "PySine", "sample_rate": 20_000.0}}
    assert camera_config(config).source == OpenDAQSourceConfig(connection=connection, channel="PySine")


# ---- helpers ------------------------------------------------------------------------------------
def collect(sub, seconds: float) -> list:
    blocks, deadline = [], time.monotonic() + seconds
    while time.monotonic() < deadline:
        blocks += sub.read(timeout=0.05)
    return blocks


def safe_collect(sub, seconds: float) -> list:
    try:
        return collect(sub, seconds)
    except StreamFormatError:
        return []


def contiguous(blocks) -> bool:
    return bool(blocks) and all(b.first_index == a.end_index for a, b in pairwise(blocks))
