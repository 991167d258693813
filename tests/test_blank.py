"""The blank ablation: the camera streams as in training, but every frame is a constant image."""

from __future__ import annotations

import time

import numpy as np
import pytest

from spectrobot_lerobot import SpectrobotCamera, SpectrobotCameraConfig
from spectrobot_lerobot.errors import SourceLostError
from spectrobot_lerobot.sources import open_sources


@pytest.mark.parametrize("level", [0, 128])
def test_every_frame_is_the_constant_image_while_samples_still_flow(level):
    cam = SpectrobotCamera(SpectrobotCameraConfig(blank=True, blank_level=level, width=160, height=96))
    cam.connect()
    try:
        assert open_sources() == {("simulated", "seed=0"): 1}  # the device is really opened
        first = cam.frame_info
        frames = [cam.read(), cam.async_read(500)]
        time.sleep(0.4)
        frames.append(cam.read_latest())
        info = cam.frame_info
        assert info.frame > first.frame and info.newest_index > first.newest_index and info.lost_samples == 0
        for frame in frames:
            assert frame.shape == (96, 160, 3) and frame.dtype == np.uint8
            assert (frame == level).all()
        # the spectrogram itself is still computed: the blank hides it, it does not stop it
        assert not (cam._maker.engine.image() == level).all()
    finally:
        cam.disconnect()


def test_a_blank_camera_reports_device_faults_like_a_normal_one():
    cam = SpectrobotCamera(SpectrobotCameraConfig(blank=True))
    cam.connect()
    try:
        source = cam._source

        def dead_poll():
            raise SourceLostError("simulated seed=0: gone (test)")

        source._poll = dead_poll
        with pytest.raises(SourceLostError, match="gone"):
            deadline = time.perf_counter() + 2.0
            while time.perf_counter() < deadline:
                cam.read_latest()
                time.sleep(0.01)
    finally:
        cam.disconnect()


@pytest.mark.parametrize("level", [-1, 256, 1.5, True])
def test_blank_level_must_be_a_grey_level(level):
    with pytest.raises(ValueError, match="blank_level"):
        SpectrobotCameraConfig(blank=True, blank_level=level)
