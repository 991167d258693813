"""The camera on the Teensy backend: the typed config as Python and YAML give it, two cameras on one port.
(Unplug, replug and every other fault: tests/faults/test_faults_teensy.py.)"""

from __future__ import annotations

import time

import numpy as np
import pytest
from teensy_fakes import FakeDevice

from spectrobot_lerobot.camera import SpectrobotCamera
from spectrobot_lerobot.config import SpectrobotCameraConfig, camera_config
from spectrobot_lerobot.sources import TeensySourceConfig, open_sources

pytestmark = pytest.mark.timeout(60)


def camera(port: str, **source) -> SpectrobotCamera:
    settings = {"port": port, "channel": 1, "sample_rate": 20_000, "range": 10.24}
    return SpectrobotCamera(SpectrobotCameraConfig(source=TeensySourceConfig(**{**settings, **source}), n_fft=64))


def test_config_errors_name_the_field():
    with pytest.raises(ValueError, match=r"source\.range=3\.0 .*is invalid for source type 'teensy'"):
        SpectrobotCameraConfig(source=TeensySourceConfig(port="/dev/ttyACM2", range=3.0))
    with pytest.raises(ValueError, match=r"source\.port='' is invalid for source type 'teensy'"):
        SpectrobotCameraConfig(source=TeensySourceConfig())
    with pytest.raises(ValueError, match=r"source\.range=3\.0"):  # as YAML or --robot.cameras give it
        camera_config({"type": "spectrobot", "source": {"type": "teensy", "port": "/dev/ttyACM2", "range": 3.0}})


def test_yaml_mapping_decodes_to_the_typed_config():
    config = camera_config({"type": "spectrobot", "n_fft": 64,
                            "source": {"type": "teensy", "port": "/dev/ttyACM0", "channel": "AIN2", "range": 5.12}})
    assert config.source == TeensySourceConfig(port="/dev/ttyACM0", channel="AIN2", range=5.12)
    assert config.source.chain == "teensy" and config.sample_rate == 20_000.0


def test_two_cameras_on_one_port(fake: FakeDevice):
    fake.plug()
    a, b = camera(fake.port, channel=0), camera(fake.port, channel="AIN5", range=5.12, unipolar=True)
    a.connect()
    try:
        b.connect()
        try:
            assert open_sources() == {("teensy", fake.port): 2}  # one connection
            time.sleep(0.3)
            assert a.read_latest().shape == b.read_latest().shape == (224, 224, 3)
            assert a.read_latest().dtype == np.uint8
        finally:
            b.disconnect()
        time.sleep(0.1)
        a.read_latest()
        assert a.frame_info.lost_samples == 0  # b's arrival and departure were pauses, not gaps
    finally:
        a.disconnect()
