"""spectrobot-view, headless: a PNG with the camera frame and labelled axes, or an mp4 of N seconds."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from spectrobot_lerobot import SpectrobotCameraConfig
from spectrobot_lerobot.cli import view
from spectrobot_lerobot.cli.view import LEFT, TOP, compose, frequency_ticks, frequency_to_row, main, view_size

from .conftest import run_main


@pytest.mark.parametrize("settings", [{}, {"n_fft": 64, "f_min": 2_000, "f_max": 6_000}])
def test_the_frequency_axis_puts_the_bands_top_bin_in_row_0_and_its_lowest_in_the_last_row(settings):
    s = SpectrobotCameraConfig(**settings).spectrogram_settings()
    bins = s.frequencies[s.band]
    half = s.height / len(bins) / 2  # a bin's centre lies half a bin's rows inside its span
    assert frequency_to_row(s, bins[-1]) == pytest.approx(half)
    assert frequency_to_row(s, bins[0]) == pytest.approx(s.height - half)
    ticks = frequency_ticks(s)
    assert len(ticks) >= 4 and [f for f, _ in ticks] == sorted(f for f, _ in ticks)
    assert all(np.diff([row for _, row in ticks]) < 0)  # higher frequency, higher up


def test_compose_shows_the_frame_itself_and_labels_every_tick():
    cfg = SpectrobotCameraConfig()
    frame = np.random.default_rng(0).integers(0, 256, (224, 224, 3), dtype=np.uint8)
    img = compose(frame, cfg, "g", scale=2)
    assert img.shape[1::-1] == view_size(cfg.spectrogram_settings(), 2)
    np.testing.assert_array_equal(img[TOP:TOP + 448:2, LEFT:LEFT + 448:2], frame)
    for _, row in frequency_ticks(cfg.spectrogram_settings()):
        y = round(TOP + row * 2)
        label = img[max(0, y - 6):y + 7, 5:LEFT - 10]
        assert (label > 150).any(), f"no tick label next to row {y}"


def test_view_writes_a_png_without_a_display(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.chdir(tmp_path)
    assert not view.has_display()
    assert run_main(main, ["--n_fft", "64", "--channel", "2", "--scale", "1"]) == 0
    img = cv2.imread(str(tmp_path / "spectrobot-view.png"))
    cfg = SpectrobotCameraConfig(n_fft=64)
    assert img.shape[1::-1] == view_size(cfg.spectrogram_settings(), 1)
    spectrogram = img[TOP:TOP + 224, LEFT:LEFT + 224]
    assert spectrogram.max(axis=0).min() > 0  # the history was full: no black column
    assert "spectrobot-view.png" in capsys.readouterr().out


def test_view_records_an_mp4_of_n_seconds(tmp_path):
    out = tmp_path / "view.mp4"
    assert run_main(main, ["--n_fft", "64", "--seconds", "0.5", "--out", str(out), "--scale", "1"]) == 0
    video = cv2.VideoCapture(str(out))
    try:
        frames = []
        while True:
            ok, frame = video.read()
            if not ok:
                break
            frames.append(frame)
    finally:
        video.release()
    assert len(frames) == 15  # 0.5 s at 30 fps
    assert frames[0].shape[1::-1] == view_size(SpectrobotCameraConfig(n_fft=64).spectrogram_settings(), 1)


def test_view_rejects_an_unknown_output_type(tmp_path, capsys):
    assert run_main(main, ["--out", str(tmp_path / "x.gif")]) == 2
    assert "--out" in capsys.readouterr().err
