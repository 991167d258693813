"""The camera on the Teensy backend: the issue's config records, an unplug is reported, a replug works."""

from __future__ import annotations

import time

import numpy as np
import pytest
from teensy_fakes import FakeDevice

from spectrobot_lerobot.camera import SpectrobotCamera
from spectrobot_lerobot.config import SpectrobotCameraConfig
from spectrobot_lerobot.errors import SourceLostError

pytestmark = pytest.mark.timeout(60)


def camera(port: str, **overrides) -> SpectrobotCamera:
    settings = {"source": "teensy", "port": port, "channel": 1, "sample_rate": 20_000, "range": 10.24}
    return SpectrobotCamera(SpectrobotCameraConfig(**{**settings, **overrides}))


def test_config_errors_name_the_field():
    with pytest.raises(ValueError, match="range=3.0"):
        SpectrobotCameraConfig(source="teensy", port="/dev/ttyACM2", range=3.0)
    with pytest.raises(ValueError, match="port=''"):
        SpectrobotCameraConfig(source="teensy")


def test_unplug_raises_within_a_second_naming_the_port_and_replug_reconnects(fake: FakeDevice):
    fake.plug("--exit-after", "400")  # 0.8 s of frames, then the port closes
    cam = camera(fake.port)
    cam.connect()
    try:
        frame = cam.read_latest()
        assert frame.shape == (224, 224, 3) and frame.dtype == np.uint8
        fake.wait_exit()
        gone = time.monotonic()
        with pytest.raises(SourceLostError) as err:
            while time.monotonic() - gone < 1.0:
                cam.read_latest(max_age_ms=2_000)
                time.sleep(0.01)
        assert time.monotonic() - gone < 1.0
        assert fake.port in str(err.value)
    finally:
        cam.disconnect()
    fake.unplug()
    fake.plug()
    cam.connect()
    try:
        time.sleep(0.3)
        assert cam.read_latest().shape == (224, 224, 3)
        assert cam.frame_info is not None and cam.frame_info.lost_samples == 0
    finally:
        cam.disconnect()


def test_two_cameras_on_one_port(fake: FakeDevice):
    fake.plug()
    a, b = camera(fake.port, channel=0), camera(fake.port, channel="AIN5", range=5.12, unipolar=True)
    a.connect()
    try:
        b.connect()
        try:
            time.sleep(0.3)
            assert a.read_latest().shape == b.read_latest().shape == (224, 224, 3)
        finally:
            b.disconnect()
        time.sleep(0.1)
        a.read_latest()
    finally:
        a.disconnect()
