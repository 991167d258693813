"""Every invalid setting is refused when the config is made, naming the field and what is allowed."""

from __future__ import annotations

import pytest

from spectrobot_lerobot import SpectrobotCameraConfig


def test_defaults_are_complete_and_the_paper_reference():
    cfg = SpectrobotCameraConfig()
    s = cfg.spectrogram_settings()
    assert cfg.type == "spectrobot" and cfg.source == "simulated"
    assert (s.sample_rate, s.n_fft, s.f_min, s.band_max, s.db_min, s.db_max) == (20_000, 512, 0, 10_000, -110, -40)
    assert (cfg.width, cfg.height, cfg.fps) == (224, 224, 30)


@pytest.mark.parametrize(("changes", "names"), [
    ({"n_fft": 1000}, ["n_fft=1000", "power of two"]),
    ({"n_fft": 131072}, ["n_fft=131072", "16 to 65536"]),
    ({"f_max": 10_001}, ["f_max=10001", "Nyquist"]),
    ({"f_min": 5_000, "f_max": 5_000}, ["f_min=5000", "below f_max"]),
    ({"db_min": -40, "db_max": -40}, ["db_min=-40", "db_max=-40"]),
    ({"width": 0}, ["width=0", "positive"]),
    ({"height": -1}, ["height=-1", "positive"]),
    ({"fps": 0}, ["fps=0", "positive"]),
    ({"window": "kaiser"}, ["window='kaiser'", "'tukey', 'hann'"]),
    ({"source": "webcam"}, ["source='webcam'", "simulated", "opendaq", "teensy"]),
    ({"sample_rate": 400_000}, ["sample_rate=400000", "200000"]),
    ({"channel": 8}, ["channel=8", "0..7"]),
])
def test_invalid_values_raise_naming_field_value_and_allowed(changes, names):
    with pytest.raises(ValueError) as err:
        SpectrobotCameraConfig(**changes)
    for name in names:
        assert name in str(err.value)
