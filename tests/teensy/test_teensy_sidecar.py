"""The raw sidecar on the Teensy backend (the fake device runs the firmware's C on a real pty): every sample
kept in volts at its scan index, each one the device's known code, a frame lost on the link a listed gap
of exactly its scans, and the delivered frames replayed byte for byte."""

from __future__ import annotations

import numpy as np
import pytest
from teensy_fakes import FakeDevice

from spectrobot_lerobot.camera import SpectrobotCamera
from spectrobot_lerobot.config import SpectrobotCameraConfig
from spectrobot_lerobot.replay import SessionRenderer, deliveries
from spectrobot_lerobot.sidecar import read_sessions
from spectrobot_lerobot.sources import TeensySourceConfig

pytestmark = pytest.mark.timeout(60)
SPF = 40  # scans per frame at 20 kS/s
CHANNEL = 3


def volts(scans: np.ndarray) -> np.ndarray:
    """fake_device.c: the code of channel c at scan i is (i * 40503 + c * 7919) mod 65536; +-10.24 V bipolar."""
    codes = (scans * 40503 + CHANNEL * 7919) % 65536
    return (codes - 32768) * (20.48 / 65536)


def test_the_sidecar_keeps_every_teensy_sample_and_the_lost_frame(fake: FakeDevice, tmp_path):
    fake.plug("--drop", "60")  # data frame 60 never reaches the host
    cam = SpectrobotCamera(SpectrobotCameraConfig(
        source=TeensySourceConfig(port=fake.port, channel=CHANNEL, sample_rate=20_000), n_fft=64, raw_dir=tmp_path))
    cam.connect(warmup=False)
    delivered = []
    try:
        while cam.frame_info is None or cam.frame_info.newest_index < 100 * SPF:
            delivered.append(cam.read())
        lost = cam.frame_info.lost_samples
    finally:
        cam.disconnect()
    (session,) = read_sessions(tmp_path)
    assert session.channels[0].unit == "V" and session.channels[0].name == "AIN3"
    assert lost == SPF and session.gaps(0) == [(60 * SPF, SPF)]
    x, first = session.samples(0)
    index = np.arange(first, first + len(x))
    kept = ~np.isnan(x)
    assert (~kept).sum() == SPF and np.isnan(x[60 * SPF - first:61 * SPF - first]).all()
    np.testing.assert_allclose(x[kept], volts(index[kept]), rtol=0, atol=1e-12)  # each sample its code
    renderer = SessionRenderer(session, session.config())
    made = deliveries([session])
    assert len(made) == len(delivered)
    for d, frame in zip(made, delivered, strict=True):
        np.testing.assert_array_equal(renderer.image(d.newest), frame)
