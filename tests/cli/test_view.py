"""spectrobot-view: a PNG whose spectrogram is the camera frame, an H.264 mp4 of N seconds, a live window."""

from __future__ import annotations

import os
import select
import subprocess

import numpy as np
import pytest
from system_parts import XVFB, require_program

from spectrobot_lerobot import SpectrobotCamera, SpectrobotCameraConfig
from spectrobot_lerobot.cli import figures, view
from spectrobot_lerobot.cli.view import ViewConfig, main

from .conftest import run_main, run_script


def test_the_figure_shows_the_frame_itself_on_axes_in_hz_and_seconds():
    cam = SpectrobotCamera(SpectrobotCameraConfig(n_fft=256))
    frame = np.repeat(np.random.default_rng(0).integers(0, 256, (224, 224, 1), dtype=np.uint8), 3, axis=2)
    cam.unit = "g"
    fig = figures.figure(7.5, 4.8, 110)
    view.draw(fig, frame, cam, ViewConfig())
    ax = fig.axes[0]
    left, right, bottom, top = ax.get_images()[0].get_extent()
    assert (left, right) == (pytest.approx(-224 * 128 / 20_000), 0.0)
    assert bottom < 0 < 10_000 < top  # the band's bins, half a bin beyond each end
    assert ax.get_ylabel() == "frequency (Hz)" and "time" in ax.get_xlabel()
    bar = fig.axes[1]
    ticks = [t for t in bar.get_yticks() if -110 <= t <= -40]
    assert ticks == [-110, -100, -90, -80, -70, -60, -50, -40]  # a dB colorbar ticked every 10 dB
    pixels = figures.rgb(fig)
    x0, y0, x1, y1 = ax.get_window_extent().extents
    h = pixels.shape[0]
    for r, c in [(2, 2), (10, 200), (111, 50), (221, 221), (150, 17)]:  # frame pixel centres (spines aside)
        x = int(x0 + (c + 0.5) / 224 * (x1 - x0))
        y = int(h - (y1 - (r + 0.5) / 224 * (y1 - y0)))
        assert abs(int(pixels[y, x, 0]) - int(frame[r, c, 0])) <= 1, (r, c)


def test_a_video_frame_is_the_pixels_of_a_full_redraw():
    # the video redraws only the image and its axes frame; each frame must still be the whole figure
    cam = SpectrobotCamera(SpectrobotCameraConfig(n_fft=256))
    cam.unit = "g"
    rng = np.random.default_rng(1)
    frames = [np.repeat(rng.integers(0, 256, (224, 224, 1), dtype=np.uint8), 3, axis=2) for _ in range(3)]
    fig = figures.figure(7.5, 4.8, 80)
    image = view.draw(fig, frames[0], cam, ViewConfig())
    render = view.video_renderer(fig, image, cam)
    fast = [render(f) for f in frames]
    for frame, pixels in zip(frames, fast, strict=True):
        full = figures.figure(7.5, 4.8, 80)
        view.draw(full, frame, cam, ViewConfig())
        differ = np.abs(pixels.astype(int) - figures.rgb(full)).max(axis=2)
        # only where a tick mark's antialiased end meets the axes frame (blended in another order)
        assert np.count_nonzero(differ) <= 20 and differ.max() <= 16, (np.count_nonzero(differ), differ.max())
    assert not np.array_equal(fast[0], fast[1])  # each frame shows its own data


def test_view_writes_a_png_without_a_display(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.chdir(tmp_path)
    assert not view.has_display()
    assert run_main(main, ["--camera.n_fft=64", "--camera.source.channel=2"]) == 0
    from PIL import Image

    img = np.asarray(Image.open(tmp_path / "spectrobot-view.png"))
    assert img.shape[:2] == (round(4.8 * 110), round(7.5 * 110))
    assert "spectrobot-view.png" in capsys.readouterr().out


def test_view_records_a_browser_playable_h264_mp4_of_n_seconds(tmp_path):
    import av

    out = tmp_path / "view.mp4"
    assert run_main(main, ["--camera.n_fft=64", "--seconds=0.5", f"--out={out}", "--dpi=60"]) == 0
    with av.open(str(out)) as container:
        stream = container.streams.video[0]
        assert (stream.codec_context.name, stream.pix_fmt) == ("h264", "yuv420p")
        assert sum(1 for _ in container.decode(stream)) == 15  # 0.5 s at 30 fps


def test_view_rejects_an_unknown_output_type(tmp_path, capsys):
    assert run_main(main, [f"--out={tmp_path / 'x.gif'}"]) == 2
    assert "out=" in capsys.readouterr().err


def test_the_live_window_runs_on_a_real_x_server(tmp_path):
    require_program(XVFB[0], "an X server for the live window", XVFB[1])
    ready, announce = os.pipe()  # -displayfd: the server picks a free display and writes it there once it listens
    xvfb = subprocess.Popen(["Xvfb", "-displayfd", str(announce), "-screen", "0", "1280x1024x24", "-nolisten", "tcp"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, pass_fds=(announce,))
    os.close(announce)
    try:
        with os.fdopen(ready) as pipe:
            assert select.select([pipe], [], [], 60)[0], "Xvfb did not start listening within 60 s"
            display = ":" + pipe.readline().strip()
        assert display != ":", f"Xvfb exited (status {xvfb.poll()})"
        os.environ["DISPLAY"] = display
        try:
            result = run_script("spectrobot-view", "--seconds=3", "--camera.width=64", cwd=tmp_path)
        finally:
            del os.environ["DISPLAY"]
        assert result.returncode == 0, result.stderr[-2000:]
        shown = int(result.stdout.split("showed ")[1].split()[0])
        assert shown >= 5 and "in a window" in result.stdout  # frames drawn in a Tk window on the X server
        assert not list(tmp_path.iterdir())  # nothing written instead
    finally:
        xvfb.terminate()
        xvfb.wait(5)
