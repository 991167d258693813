"""The spectrogram definition: scipy-exact PSD, streaming == offline byte for byte, and what pixels mean."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import scipy.signal

from spectrobot_lerobot.dsp import (
    SpectrogramSettings,
    StreamingSpectrogram,
    render_spectrogram,
    spectrogram_psd,
)
from spectrobot_lerobot.dsp.image import area_weights


def random_settings(rng: np.random.Generator) -> dict:
    n_fft = int(2 ** rng.integers(4, 13))  # 16 .. 4096
    fs = float(rng.choice([8_000, 20_000, 44_100, 51_200, 200_000]) * rng.uniform(0.5, 1.5))
    f_min = float(rng.choice([0.0, rng.uniform(0, fs / 4)]))
    f_max = None if rng.random() < 0.4 else float(rng.uniform(f_min + 4 * fs / n_fft, fs / 2))
    f_max = None if f_max is not None and f_max > fs / 2 else f_max
    db_min = float(rng.uniform(-140, -60))
    return dict(
        sample_rate=fs, n_fft=n_fft, f_min=f_min, f_max=f_max, db_min=db_min,
        db_max=db_min + float(rng.uniform(10, 90)), window=str(rng.choice(["tukey", "hann"])),
        tukey_alpha=float(rng.uniform(0, 1)), width=int(rng.integers(1, 225)), height=int(rng.integers(1, 300)),
    )


def test_settings_defaults_are_the_paper_reference_condition():
    s = SpectrogramSettings()
    assert (s.sample_rate, s.n_fft, s.band_max, s.width, s.height) == (20_000, 512, 10_000, 224, 224)
    assert s.hop == 256 and s.history == 512 + 223 * 256
    assert round(s.seconds, 2) == 2.88  # the paper's 2.9 s for n_FFT 512 at 20 kS/s


@pytest.mark.parametrize("seed", range(60))
def test_streaming_equals_offline_and_psd_equals_scipy(seed):
    rng = np.random.default_rng(seed)
    kw = random_settings(rng)
    fs = kw.pop("sample_rate")
    s = SpectrogramSettings(sample_rate=fs, **kw)
    # long enough to scroll the image (but bounded for the 1-sample-block cases)
    n = int(s.history * rng.uniform(0.3, 1.6)) + int(rng.integers(0, s.n_fft))
    block_mode = seed % 4  # 0: single samples, 1: random, 2: larger than the history, 3: hop-sized
    if block_mode == 0:
        n = min(n, 6_000)
    t = np.arange(n) / fs
    x = 1e-4 * rng.standard_normal(n) + 3e-3 * np.sin(2 * np.pi * rng.uniform(0, fs / 2) * t) + 0.5

    engine = StreamingSpectrogram(s)
    i = 0
    while i < n:
        size = {0: 1, 1: int(rng.integers(1, 5_000)), 2: s.history + 17, 3: s.hop}[block_mode]
        engine.push(x[i:i + size], first_index=i if rng.random() < 0.5 else None)
        i += size
    expected = render_spectrogram(x, fs, **kw)
    assert expected.shape == (s.height, s.width, 3) and expected.dtype == np.uint8
    np.testing.assert_array_equal(engine.image(), expected)

    freqs, times, psd = spectrogram_psd(x, fs, **kw)
    window = ("tukey", kw["tukey_alpha"]) if kw["window"] == "tukey" else "hann"
    f_ref, t_ref, p_ref = scipy.signal.spectrogram(x, fs, window=window, nperseg=s.n_fft, noverlap=s.n_fft // 2,
                                               detrend="constant", scaling="density")
    shown = min(p_ref.shape[1], s.width)
    assert psd.shape == (len(freqs), shown) and times.shape == (shown,)
    np.testing.assert_allclose(freqs, f_ref[s.band], rtol=1e-12)
    np.testing.assert_allclose(times, t_ref[len(t_ref) - shown:], rtol=1e-12)
    if shown:
        np.testing.assert_allclose(psd, p_ref[s.band, p_ref.shape[1] - shown:], rtol=1e-9, atol=0)


def test_multichannel_streaming_matches_each_channel_offline():
    rng = np.random.default_rng(5)
    s = SpectrogramSettings(sample_rate=51_200.0, n_fft=256, width=100, height=64)
    x = rng.standard_normal((40_000, 3)) * np.array([1e-4, 1e-3, 1e-2])
    engine = StreamingSpectrogram(s, channels=3)
    for start in range(0, len(x), 997):
        engine.push(x[start:start + 997])
    for c in range(3):
        np.testing.assert_array_equal(engine.image(c), render_spectrogram(x[:, c], s.sample_rate, n_fft=256,
                                                                          width=100, height=64))
    assert len({engine.image(c).tobytes() for c in range(3)}) == 3


def test_gap_is_counted_and_drawn_black_like_nan_offline():
    rng = np.random.default_rng(2)
    fs, kw = 20_000.0, dict(n_fft=64, width=120, height=40, db_min=-90.0, db_max=-20.0)
    x = 1e-2 * rng.standard_normal(5_000)  # 155 columns: the gap stays in view
    engine = StreamingSpectrogram(SpectrogramSettings(sample_rate=fs, **kw))
    engine.push(x[:3_000], first_index=0)
    engine.push(x[3_123:], first_index=3_123)  # 123 samples lost
    assert engine.lost_samples == 123
    holed = x.copy()
    holed[3_000:3_123] = np.nan
    image = engine.image()
    np.testing.assert_array_equal(image, render_spectrogram(holed, fs, **kw))
    black = np.flatnonzero(image[:, :, 0].max(axis=0) == 0)
    # columns touching samples 3000..3122 (hop 32): those starting in (3000-64, 3123)
    assert len(black) == len([k for k in range(250) if 3_000 - 64 < 32 * k < 3_123])


def test_gap_longer_than_the_history_blanks_then_refills():
    s = SpectrogramSettings(sample_rate=1_000.0, n_fft=16, width=10, height=8, db_min=-60, db_max=0)
    engine = StreamingSpectrogram(s)
    engine.push(np.random.default_rng(0).standard_normal(200), first_index=0)
    engine.push(np.zeros(0), first_index=10_000)
    assert engine.lost_samples == 9_800 and engine.image().max() == 0
    engine.push(np.random.default_rng(1).standard_normal(16 + 8 * 3), first_index=10_000)
    assert (engine.image()[:, :, 0].max(axis=0) > 0).sum() == 4


def test_overlapping_samples_are_refused():
    engine = StreamingSpectrogram(SpectrogramSettings())
    engine.push(np.zeros(100), first_index=0)
    with pytest.raises(ValueError, match="overlap"):
        engine.push(np.zeros(10), first_index=50)


def test_before_the_history_is_full_the_missing_columns_are_black():
    s = SpectrogramSettings()
    x = 1e-2 * np.random.default_rng(0).standard_normal(s.n_fft + 9 * s.hop)  # 10 columns
    img = render_spectrogram(x, s.sample_rate)
    lit = img[:, :, 0].max(axis=0) > 0
    assert not lit[:-10].any() and lit[-10:].all()


def test_known_sine_lands_on_expected_row_and_louder_is_brighter():
    fs, f0 = 20_000.0, 3_000.0
    s = SpectrogramSettings(sample_rate=fs)
    t = np.arange(s.history) / fs
    rows = []
    for amp in (1e-3, 1e-2):
        img = render_spectrogram(amp * np.sin(2 * np.pi * f0 * t), fs)
        profile = img[:, :, 0].mean(axis=1)
        rows.append((int(np.argmax(profile)), profile.max()))
    expected_row = s.height - 1 - int(f0 / s.band_max * s.height)  # low frequencies at the bottom
    assert abs(rows[0][0] - expected_row) <= 1 and abs(rows[1][0] - expected_row) <= 1
    assert rows[1][1] > rows[0][1] + 30  # +20 dB is 73 grey levels in the default 70 dB window


def test_pixel_is_the_fixed_db_window():
    # a white noise of known density sits at a known grey level, whatever else is in the frame
    fs, density = 20_000.0, 1e-8  # -80 dB re 1 unit^2/Hz
    x = np.random.default_rng(3).standard_normal(200_000) * np.sqrt(density * fs / 2)
    img = render_spectrogram(x, fs, db_min=-110, db_max=-40)
    expected = (-80 - -110) / 70 * 255
    assert abs(np.median(img) - expected) < 8
    louder = render_spectrogram(10 * x, fs, db_min=-110, db_max=-40)  # +20 dB
    assert abs(np.median(louder) - (expected + 20 / 70 * 255)) < 8


def test_silence_is_black():
    assert render_spectrogram(np.zeros(200_000), 20_000.0).max() == 0
    assert render_spectrogram(np.full(200_000, 3.0), 20_000.0).max() == 0  # DC is detrended away


def test_frequency_axis_is_linear_and_band_cropped():
    s = SpectrogramSettings(sample_rate=200_000.0, n_fft=4096, f_min=1_000.0, f_max=9_000.0)
    f = s.frequencies[s.band]
    assert f[0] >= 1_000 and f[-1] <= 9_000 and np.allclose(np.diff(f), 200_000 / 4096)


def test_area_weights_preserve_a_constant_and_cover_every_bin():
    for bins, rows in ((257, 224), (33, 224), (2049, 224), (10, 3), (1, 5)):
        index, weight = area_weights(bins, rows)
        assert np.allclose(weight.sum(axis=1), 1.0)
        total = np.zeros(bins)
        np.add.at(total, index.ravel(), weight.ravel())
        assert np.allclose(total, rows / bins)  # every bin contributes its share, no more


@pytest.mark.parametrize(("field", "value", "allowed"), [
    ("n_fft", 500, "power of two"), ("n_fft", 8, "16 to 65536"), ("f_max", 12_000, "Nyquist"),
    ("f_min", 10_000, "below f_max"), ("db_min", -30, "db_min must be below db_max"),
    ("window", "blackman", "tukey"), ("width", 0, "from 1 to 4096"), ("height", -3, "from 1 to 4096"),
    ("height", 5000, "from 1 to 4096"), ("width", 2.5, "whole number"), ("tukey_alpha", 2.0, "from 0 to 1"),
    ("sample_rate", 0, "from 100 to 1e+07"), ("sample_rate", float("inf"), "from 100 to 1e+07"),
    ("sample_rate", 1e-300, "from 100"),
    ("db_min", float("nan"), "finite"), ("db_max", float("inf"), "finite"), ("db_min", "-100", "finite"),
    ("f_min", "0", "a number >= 0 Hz"), ("f_min", float("-inf"), "finite number >= 0 Hz"),
    ("f_max", float("nan"), "finite"), ("n_fft", 512.0, "power of two"),
    ("n_fft", True, "power of two"), ("tukey_alpha", float("nan"), "from 0 to 1"),
])
def test_invalid_settings_name_the_field_and_what_is_allowed(field, value, allowed):
    with pytest.raises(ValueError) as err:
        SpectrogramSettings(**{field: value})
    assert field in str(err.value) and allowed in str(err.value)


def test_an_image_too_long_for_memory_or_for_patience_is_refused():
    with pytest.raises(ValueError, match="more than 16777216"):
        SpectrogramSettings(n_fft=8192, width=4096, sample_rate=200_000)
    with pytest.raises(ValueError, match="would span 5123 s, more than 600 s"):
        SpectrogramSettings(n_fft=512, width=2000, sample_rate=100)


@pytest.mark.parametrize("seed", range(12))
def test_psd_equals_scipys_short_time_fft(seed):
    """The definition pinned to `ShortTimeFFT` too (scipy calls `signal.spectrogram` legacy): segments at
    k*hop, one-sided PSD with the non-edge bins doubled ('onesided2X', scale_to='psd'), mean removed."""
    rng = np.random.default_rng(1000 + seed)
    kw = random_settings(rng)
    fs = kw.pop("sample_rate")
    s = SpectrogramSettings(sample_rate=fs, **kw)
    n = int(s.history * rng.uniform(0.3, 1.6)) + int(rng.integers(0, s.n_fft))
    t = np.arange(n) / fs
    x = 1e-4 * rng.standard_normal(n) + 3e-3 * np.sin(2 * np.pi * rng.uniform(0, fs / 2) * t) + 0.5
    freqs, times, psd = spectrogram_psd(x, fs, **kw)
    sft = scipy.signal.ShortTimeFFT(s.window_values, hop=s.hop, fs=fs, fft_mode="onesided2X", scale_to="psd")
    p_ref = sft.spectrogram(x, detr="constant", p0=0, p1=(n - s.n_fft // 2) // s.hop, k_offset=s.n_fft // 2)
    p_ref = p_ref[:, :s.complete_columns(n)]  # the columns whose segment lies inside the samples
    shown = min(p_ref.shape[1], s.width)
    assert psd.shape == (len(freqs), shown)
    np.testing.assert_allclose(freqs, sft.f[s.band], rtol=1e-12)
    t_ref = sft.t(n, p0=0, p1=(n - s.n_fft // 2) // s.hop, k_offset=s.n_fft // 2)[:s.complete_columns(n)]
    np.testing.assert_allclose(times, t_ref[len(t_ref) - shown:], rtol=1e-12)
    if shown:
        np.testing.assert_allclose(psd, p_ref[s.band, p_ref.shape[1] - shown:], rtol=1e-9, atol=0)


@pytest.mark.parametrize("n", [5_000, 60_000])  # shorter than one image history (black columns), and longer
def test_the_image_comes_with_its_time_axis(n):
    fs, kw = 20_000.0, {"n_fft": 256, "width": 64, "height": 32}
    x = np.random.default_rng(3).standard_normal(n)
    image, times = render_spectrogram(x, fs, with_times=True, **kw)
    np.testing.assert_array_equal(image, render_spectrogram(x, fs, **kw))
    _, shown, psd = spectrogram_psd(x, fs, **kw)
    assert times.shape == (64,) and np.all(np.diff(times) == pytest.approx(128 / fs))
    np.testing.assert_allclose(times[64 - psd.shape[1]:], shown)  # the drawn columns: spectrogram_psd's axis
    assert (times[:64 - psd.shape[1]] <= 0).all() and not image[:, :64 - psd.shape[1]].any()  # before the start


def test_scipy_signal_is_imported_by_a_camera_or_an_engine_not_by_the_package():
    """Importing scipy.signal costs ~1 CPU-s: not in every process that loads the plugin, and not inside a
    camera's connect() either (a subscription fills while it waits; the first frame's deadline is ~1 s): the
    camera's construction pays it, as an engine's does where no camera is made (spectrobot-render). Two fresh
    processes: the plugin as LeRobot loads it, then a camera; the DSP alone (no LeRobot), then an engine."""
    made = {"camera": "import lerobot_camera_spectrobot\nfrom spectrobot_lerobot import SpectrobotCamera, "
                      "SpectrobotCameraConfig\nbefore = 'scipy.signal' in sys.modules\n"
                      "SpectrobotCamera(SpectrobotCameraConfig())",
            "engine": "from spectrobot_lerobot.dsp import SpectrogramSettings, StreamingSpectrogram\n"
                      "before = 'scipy.signal' in sys.modules\nStreamingSpectrogram(SpectrogramSettings())"}
    runs = {what: subprocess.Popen([sys.executable, "-c", f"import sys\n{code}\n"
                                    "print(before, 'scipy.signal' in sys.modules)"],
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            for what, code in made.items()}
    for what, run in runs.items():
        out, err = run.communicate(timeout=120)
        assert run.returncode == 0 and out.split() == ["False", "True"], f"{what}: {out}{err}"
