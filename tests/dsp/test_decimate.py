"""Decimation: streaming equals offline byte for byte, it is the FIR it claims to be, aliases are rejected,
and the camera's decimated frame is the offline render of the same samples."""

from __future__ import annotations

import numpy as np
import pytest

from spectrobot_lerobot.dsp.decimate import PASSBAND, STOPBAND_DB, Decimator, decimate, lowpass


@pytest.mark.parametrize("factor", [2, 5, 10])
def test_streaming_in_any_blocks_equals_offline_byte_for_byte(factor):
    rng = np.random.default_rng(factor)
    x = rng.standard_normal(40_000)
    offline, first = decimate(x, factor)
    d, parts, firsts = Decimator(factor), [], []
    i = 0
    while i < len(x):
        n = int(rng.choice([1, 7, factor, 333, 4096]))
        out, f = d.push(x[i:i + n], i)
        if f is not None:
            parts.append(out)
            firsts.append(f)
        i += n
    np.testing.assert_array_equal(np.concatenate(parts), offline)
    assert firsts[0] == first
    # the outputs sit on the grid of input index 0: output m is input sample m * factor, filtered
    reference = np.convolve(x, lowpass(factor))[np.arange(first, first + len(offline)) * factor]
    np.testing.assert_allclose(offline, reference, rtol=0, atol=1e-12)


def test_aliases_are_rejected_and_the_band_passes():
    fs, factor = 200_000, 10
    t = np.arange(200_000) / fs

    def gain_db(f: float) -> float:
        y, _ = decimate(np.sin(2 * np.pi * f * t), factor)
        return 20 * np.log10(np.sqrt(2) * np.std(y[500:]) + 1e-30)

    for f in (1_000, 5_000, PASSBAND * 10_000 - 100):
        assert abs(gain_db(f)) < 0.01  # the band up to 90 % of the new Nyquist frequency is flat
    for f in (10_000, 12_000, 30_000, 95_000):  # would alias into 0-10 kHz
        assert gain_db(f) < -STOPBAND_DB


def test_a_gap_is_never_bridged_and_is_counted():
    x = np.random.default_rng(0).standard_normal(20_000)
    d = Decimator(4)
    out_a, first_a = d.push(x[:10_000], 0)
    out_b, first_b = d.push(x[12_000:], 12_000)  # 2000 input samples lost
    assert d.lost_input == 2000
    span = len(d.taps)
    assert first_b * 4 - span + 1 >= 12_000  # the first output after the gap uses no missing sample
    np.testing.assert_array_equal(out_b, decimate(x[12_000:], 4, 12_000)[0])
    assert first_a + len(out_a) <= 10_000 // 4 + 1


def test_the_camera_with_decimation_shows_the_offline_render_of_its_samples():
    import time

    from spectrobot_lerobot import SpectrobotCamera, SpectrobotCameraConfig
    from spectrobot_lerobot.frames import render_frame
    from spectrobot_lerobot.sources import SimulatedSourceConfig
    from spectrobot_lerobot.sources.simulated import SimulatedSignal

    config = SpectrobotCameraConfig(source=SimulatedSourceConfig(sample_rate=200_000), decimate=10, n_fft=512)
    assert config.spectrogram_settings().sample_rate == 20_000 and config.spectrogram_settings().band_max == 10_000
    cam = SpectrobotCamera(config)
    cam.connect()
    try:
        time.sleep(0.4)
        with cam._cond:
            frame, info = cam._frame, cam._info
        first = cam._maker.channels[0].first_index  # the backfilled history's first sample
    finally:
        cam.disconnect()
    x = SimulatedSignal(0, 200_000).generate(0, first, info.newest_index + 1 - first)
    np.testing.assert_array_equal(frame, render_frame(config, [(x, first)]))
    assert (frame[:, :, 0].max(axis=0) > 0).all()  # a full decimated history from the first frame on
