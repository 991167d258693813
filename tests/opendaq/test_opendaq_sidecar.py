"""The raw sidecar on a real openDAQ server: every sample the device sent is kept at its index (a sine of
known frequency, sample for sample), a device-side gap stays a listed gap, and the delivered frames replay
byte for byte."""

from __future__ import annotations

import time

import numpy as np
import pytest

from spectrobot_lerobot.camera import SpectrobotCamera
from spectrobot_lerobot.config import SpectrobotCameraConfig
from spectrobot_lerobot.replay import SessionRenderer, deliveries
from spectrobot_lerobot.sidecar import read_sessions
from spectrobot_lerobot.sources import OpenDAQSourceConfig

pytestmark = pytest.mark.timeout(60, method="thread")
RATE, FREQUENCY = 20_000.0, 3_000.0  # the fresh server's Python sine (amplitude 1)


def test_the_sidecar_keeps_every_opendaq_sample_and_the_gap(fresh_server, tmp_path):
    cam = SpectrobotCamera(SpectrobotCameraConfig(
        source=OpenDAQSourceConfig(connection=fresh_server.connection, channel="PySine", sample_rate=RATE),
        n_fft=512, db_min=-70.0, db_max=40.0, raw_dir=tmp_path))
    cam.connect(warmup=False)
    delivered = []
    try:
        for _ in range(10):
            delivered.append(cam.read())
        fresh_server.command("gap 1234")  # samples lost on the device: its clock jumps
        time.sleep(0.4)
        for _ in range(10):
            delivered.append(cam.read())
        lost = cam.frame_info.lost_samples
    finally:
        cam.disconnect()
    (session,) = read_sessions(tmp_path)
    assert session.channels[0].sample_rate == RATE and session.config().source.type == "opendaq"
    assert lost == 1234 and session.gaps(0) == [(session.gaps(0)[0][0], 1234)]
    x, first = session.samples(0)
    (start, n), = session.gaps(0)
    assert np.isnan(x[start - first:start - first + n]).all()  # never filled
    # every kept sample is the server's sine: x[k+1] + x[k-1] = 2 cos(w) x[k] holds across each stretch (to the
    # server's own float error: it evaluates sin at t ~ 1.7e9 s; a sample missing, doubled or misplaced breaks
    # the recurrence by up to 2 sin(w/2) = 0.9)
    w = 2 * np.pi * FREQUENCY / RATE
    for part in (x[:start - first], x[start - first + n:]):
        assert len(part) > 1000 and not np.isnan(part).any()
        np.testing.assert_allclose(part[2:] + part[:-2], 2 * np.cos(w) * part[1:-1], atol=0.02)
        # its amplitude, from any three neighbours (x[k]^2 - x[k-1] x[k+1] = A^2 sin^2 w): the largest sample
        # is not it, since 3 kHz at 20 kS/s visits only 20 phases and may miss the crest by 9 deg (0.988)
        amplitude = np.sqrt(np.mean(part[1:-1] ** 2 - part[:-2] * part[2:])) / np.sin(w)
        assert amplitude == pytest.approx(1.0, abs=0.01)
    renderer = SessionRenderer(session, session.config())
    made = deliveries([session])
    assert len(made) == len(delivered)
    for d, frame in zip(made, delivered, strict=True):
        np.testing.assert_array_equal(renderer.image(d.newest), frame)
