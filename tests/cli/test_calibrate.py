"""spectrobot-calibrate on the simulated source: its known floor and impact resonances come out."""

from __future__ import annotations

import json

import numpy as np

from spectrobot_lerobot.cli.calibrate import analyse, main
from spectrobot_lerobot.dsp.decimate import lowpass
from spectrobot_lerobot.sources.simulated import NOISE_DENSITY, RESONANCES_HZ

from .conftest import run_main

FLOOR_DB = 10 * np.log10(NOISE_DENSITY)  # -100 dB re 1 g^2/Hz


def test_calibrate_finds_the_floor_and_the_impacts_and_suggests_a_window_that_holds_them(tmp_path, capsys):
    out = tmp_path / "cal" / "calibration.png"
    code = run_main(main, ["--seconds=6", "--camera.source.paced=false", f"--out={out}", "--clip=0.0001",
                           "--floor_clip=0.01"])
    assert code == 0
    printed = capsys.readouterr().out
    result = json.loads(out.with_suffix(".json").read_text())
    assert result["unit"] == "g" and result["lost_samples"] == 0
    # white noise: the median of a periodogram sits ln(2) (-1.6 dB) below its mean
    quiet = [b for b in result["bands"] if not any(b["f_low"] <= f < b["f_high"] for f in RESONANCES_HZ)
             and b["f_low"] > 0]
    for band in quiet:
        assert abs(band["floor_db"] - (FLOOR_DB - 1.6)) < 1.0
    # the impacts ring the gripper's modes: those bands peak far above the others
    ringing = [b for b in result["bands"] if any(b["f_low"] <= f < b["f_high"] for f in RESONANCES_HZ)]
    assert len(ringing) == 3
    assert min(b["peak_db"] for b in ringing) > np.median([b["peak_db"] for b in quiet]) + 10
    s = result["suggested"]
    assert s["db_min"] < FLOOR_DB - 5 and s["db_max"] > max(b["peak_db"] for b in ringing) - 10
    assert s["clipped"]["above"] <= 1e-4 and s["clipped"]["below"] <= 0.01
    assert result["camera"]["db_min"] == s["db_min"] and f"db_max: {s['db_max']:g}" in printed
    from PIL import Image

    assert Image.open(out).size == (800, 600)


def test_the_levels_are_what_the_camera_quantises():
    from spectrobot_lerobot.cli.calibrate import pixel_levels
    from spectrobot_lerobot.dsp import SpectrogramSettings, render_spectrogram

    s = SpectrogramSettings(width=32)
    x = np.random.default_rng(1).standard_normal(s.history) * 1e-4
    levels = pixel_levels(x, s)  # (columns, rows), lowest frequency first
    pixels = np.clip(np.rint((levels - s.db_min) / (s.db_max - s.db_min) * 255), 0, 255)
    image = render_spectrogram(x, s.sample_rate, width=32)[:, :, 0]
    assert np.abs(pixels.T[::-1] - image).max() <= 1  # float64 here, float32 in the camera


def test_calibrate_refuses_bad_settings_with_the_configs_message(tmp_path, capsys):
    assert run_main(main, ["--camera.n_fft=100", f"--out={tmp_path / 'x.png'}"]) == 2
    assert "n_fft=100 is invalid" in capsys.readouterr().err
    assert run_main(main, ["--clip=0.7"]) == 2
    assert "clip=0.7 is invalid" in capsys.readouterr().err


def test_calibrate_decimates_as_the_camera_does():
    # 200 kS/s by 10: the levels are those of the 20 kS/s samples the camera's spectrogram sees
    from spectrobot_lerobot.cli.calibrate import record
    from spectrobot_lerobot.config import camera_config

    config = camera_config({"source": {"type": "simulated", "sample_rate": 200_000, "paced": False}, "decimate": 10})
    x, unit, lost = record(config, 1.0, progress=False)
    taps = len(lowpass(10))
    assert lost == 0 and unit == "g" and 20_000 - taps // 10 - 2 <= len(x) <= 20_000 and np.isfinite(x).all()
    settings = config.spectrogram_settings()
    assert settings.sample_rate == 20_000
    result = analyse(x, settings, 1e-4, 0.01, 16)
    assert result["bands"][-1]["f_high"] <= 10_000 + 1e-6  # the axis is the decimated one
