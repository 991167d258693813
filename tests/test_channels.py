"""Several sensors in one image: up to three channels of one source in the R, G, B planes, each plane the
grey image that channel alone would give; one channel stays grey replicated to RGB."""

from __future__ import annotations

import time

import numpy as np
import pytest

from spectrobot_lerobot import SpectrobotCamera, SpectrobotCameraConfig, render_spectrogram
from spectrobot_lerobot.errors import CameraConfigError
from spectrobot_lerobot.frames import render_frame
from spectrobot_lerobot.sources import SimulatedSourceConfig
from spectrobot_lerobot.sources.simulated import SimulatedSignal


@pytest.mark.parametrize("channels", [[0, 3, 5], [2, 6]])
def test_each_plane_is_that_channels_grey_render(channels):
    config = SpectrobotCameraConfig(channels=channels, n_fft=256, width=96)
    cam = SpectrobotCamera(config)
    cam.connect()
    try:
        time.sleep(0.3)
        with cam._cond:
            frame, info = cam._frame, cam._info
        firsts = [c.first_index for c in cam._maker.channels]
    finally:
        cam.disconnect()
    assert frame.shape == (224, 96, 3) and len(info.newest_indices) == len(channels)
    signal = SimulatedSignal(0, 20_000)
    for plane, (channel, first, newest) in enumerate(zip(channels, firsts, info.newest_indices, strict=True)):
        x = signal.generate(channel, first, newest + 1 - first)
        np.testing.assert_array_equal(frame[:, :, plane], render_spectrogram(x, 20_000.0, n_fft=256, width=96)[:, :, 0])
    if len(channels) == 2:
        assert (frame[:, :, 2] == 0).all()  # no third sensor: the blue plane is dark
    assert not np.array_equal(frame[:, :, 0], frame[:, :, 1])


def test_the_offline_render_of_three_channels_matches_three_grey_renders():
    rng = np.random.default_rng(0)
    config = SpectrobotCameraConfig(channels=[0, 1, 2], width=64)
    n = config.spectrogram_settings().history + 5_000
    data = [rng.standard_normal(n) * 10 ** (k - 5) for k in range(3)]
    rgb = render_frame(config, [(x, 0) for x in data])
    for k, x in enumerate(data):
        np.testing.assert_array_equal(rgb[:, :, k], render_spectrogram(x, 20_000.0, width=64)[:, :, 0])


def test_channels_are_checked_by_the_source_type():
    with pytest.raises(CameraConfigError) as err:  # a ValueError, as draccus and LeRobot expect
        SpectrobotCameraConfig(channels=[0, 9])
    assert err.value.problems == ["channels[1]=9 is invalid for source type 'simulated': allowed 0..7 or 'ch0'..'ch7'"]
    assert str(err.value) == CameraConfigError.PREFIX + err.value.problems[0] and isinstance(err.value, ValueError)
    with pytest.raises(ValueError, match="one to three"):
        SpectrobotCameraConfig(channels=[0, 1, 2, 3])
    with pytest.raises(ValueError, match="each channel may appear once"):
        SpectrobotCameraConfig(source=SimulatedSourceConfig(), channels=[1, 1])
