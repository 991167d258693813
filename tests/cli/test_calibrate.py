"""spectrobot-calibrate on the simulated source: its known floor and impact resonances come out."""

from __future__ import annotations

import json

import cv2
import numpy as np

from spectrobot_lerobot.cli import plot
from spectrobot_lerobot.cli.calibrate import HIST, PLOT_H, PLOT_W, hist_x, main
from spectrobot_lerobot.sources.simulated import NOISE_DENSITY, RESONANCES_HZ

from .conftest import run_main

FLOOR_DB = 10 * np.log10(NOISE_DENSITY)  # -100 dB re 1 g^2/Hz


def test_calibrate_finds_the_floor_and_the_impacts_and_suggests_a_window_that_holds_them(tmp_path, capsys):
    out = tmp_path / "cal" / "calibration.png"
    code = run_main(main, ["--seconds", "6", "--paced", "false", "--out", str(out), "--clip", "0.0001",
                           "--floor-clip", "0.01"])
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

    img = cv2.imread(str(out))
    assert img.shape == (PLOT_H, PLOT_W, 3)
    lo, hi = result["plot_db_range"]
    for db in (s["db_min"], s["db_max"]):  # the suggested window's lines are drawn where they belong
        column = img[HIST[1] + 5:HIST[3] - 5, hist_x(db, lo, hi)]
        assert (column == plot.ACCENT).all(axis=1).mean() > 0.9


def test_calibrate_refuses_bad_settings_with_the_configs_message(tmp_path, capsys):
    assert run_main(main, ["--n_fft", "100", "--out", str(tmp_path / "x.png")]) == 2
    assert "n_fft=100 is invalid" in capsys.readouterr().err
    assert run_main(main, ["--clip", "0.7"]) == 2
