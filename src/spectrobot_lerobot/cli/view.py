"""spectrobot-view: the camera's live spectrogram with its frequency axis in Hz, a time axis and a dB colorbar.

A window where a display exists (matplotlib's Tk backend); otherwise, or with `--out`, a PNG of the image
once its history is full, or an H.264 mp4 of `--seconds N` that browsers play. The spectrogram area shows
the camera's frame itself, pixel for pixel, so what you see is what the policy gets.

    spectrobot-view --camera.source.type=teensy --camera.source.port=/dev/ttyACM0 --camera.sensor=pzt_disk
    spectrobot-view --camera.n_fft=64 --seconds=3 --out=view.mp4
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..camera import SpectrobotCamera
from ..config import SpectrobotCameraConfig
from . import figures
from .common import CliError, parse_config, run_tool

PROG = "spectrobot-view"
SUFFIXES = (".png", ".mp4")


@dataclass
class ViewConfig:
    camera: SpectrobotCameraConfig = field(default_factory=SpectrobotCameraConfig)  # the camera to view
    seconds: float | None = None  # how long: window until closed, PNG once the image is full, mp4 one image span
    out: Path | None = None  # write this .png or .mp4 instead of opening a window
    colormap: str = "gray"  # any matplotlib colormap; gray is exactly what the policy gets
    width_in: float = 7.5  # figure width, inches
    height_in: float = 4.8  # figure height, inches
    dpi: int = 110  # pixels per inch of the PNG or mp4, 50..600
    window: bool = True  # open a window when a display exists (false: always write a file)

    def __post_init__(self) -> None:
        if self.seconds is not None and not (isinstance(self.seconds, int | float) and 0 < self.seconds <= 3600):
            raise ValueError(f"seconds={self.seconds!r} is invalid: allowed (0, 3600]")
        if self.out is not None and self.out.suffix.lower() not in SUFFIXES:
            raise ValueError(f"out={str(self.out)!r} is invalid: give a .png or .mp4 file")
        import matplotlib

        if self.colormap not in matplotlib.colormaps:
            raise ValueError(f"colormap={self.colormap!r} is invalid: give a matplotlib colormap, e.g. gray, "
                             "viridis, magma, inferno")
        if not 50 <= self.dpi <= 600:
            raise ValueError(f"dpi={self.dpi!r} is invalid: allowed 50..600")


def has_display() -> bool:
    """A screen to draw on and a GUI toolkit matplotlib can draw there."""
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return False
    try:
        import tkinter  # noqa: F401
    except ImportError:
        return False
    return True


def label(cfg: SpectrobotCameraConfig) -> str:
    source = cfg.source
    where = next((str(getattr(source, n)) for n in ("connection", "port", "device", "world") if hasattr(source, n)),
                 "")
    text = f"{source.type} {where} channel {source.channel}".replace("  ", " ")
    return text + (f" ({cfg.sensor})" if cfg.sensor else "") + ("  BLANK" if cfg.blank else "")


def draw(fig, frame: np.ndarray, cam: SpectrobotCamera, cfg: ViewConfig):
    fig.clear()
    ax = fig.add_subplot()
    image = figures.show_spectrogram(ax, frame, cam.spectrogram, cam.unit, cmap=cfg.colormap,
                                     title=f"{label(cam.config)}\n{figures.settings_line(cam.spectrogram)}")
    return image


def write_png(cam: SpectrobotCamera, cfg: ViewConfig, out: Path) -> None:
    wait = cfg.seconds if cfg.seconds is not None else 2.0 / cam.config.fps  # connect() filled the history
    time.sleep(wait)
    fig = figures.figure(cfg.width_in, cfg.height_in, cfg.dpi)
    draw(fig, cam.read_latest(), cam, cfg)
    figures.save(fig, out)


def video_renderer(fig, image, cam: SpectrobotCamera):
    """frame -> the figure's (h, w, 3) pixels showing it. The figure is laid out and drawn once; each frame
    redraws only the image and the axes frame over it (a full redraw re-lays out every label: ~0.2 s a
    frame). The pixels are a full redraw's, but where a tick mark's antialiased end meets the axes frame
    (a few pixels a few levels apart: the two are blended in another order)."""
    ax = image.axes
    spines = list(ax.spines.values())
    for artist in (image, *spines):  # left out of the full draw: the background holds everything else
        artist.set_animated(True)
    canvas = fig.canvas
    canvas.draw()
    fig.set_layout_engine("none")
    background = canvas.copy_from_bbox(fig.bbox)

    def render(frame: np.ndarray) -> np.ndarray:
        image.set_data(figures.to_db(frame, cam.spectrogram))
        canvas.restore_region(background)
        ax.draw_artist(image)
        for spine in spines:  # over the image, as a full draw does (antialiased edges blend once)
            ax.draw_artist(spine)
        return np.asarray(canvas.buffer_rgba())[:, :, :3].copy()

    return render


def write_video(cam: SpectrobotCamera, cfg: ViewConfig, out: Path) -> int:
    """Exactly seconds x fps camera frames, then rendered into an H.264 (yuv420p) mp4."""
    import av

    fps = cam.config.fps
    seconds = cfg.seconds or cam.spectrogram.seconds
    count = max(1, round(seconds * fps))
    frames = [cam.read() for _ in tqdm(range(count), desc="recording", unit="frame", file=sys.stderr, disable=None)]
    fig = figures.figure(cfg.width_in, cfg.height_in, cfg.dpi)
    image = draw(fig, frames[0], cam, cfg)
    render = video_renderer(fig, image, cam)
    first = render(frames[0])
    h, w = (first.shape[0] // 2) * 2, (first.shape[1] // 2) * 2  # yuv420p needs even sizes
    out.parent.mkdir(parents=True, exist_ok=True)
    with av.open(str(out), "w", options={"movflags": "faststart"}) as container:
        stream = container.add_stream("libx264", rate=fps, options={"crf": "18", "preset": "veryfast"})
        stream.width, stream.height, stream.pix_fmt = w, h, "yuv420p"
        for frame in tqdm(frames, desc="encoding", unit="frame", file=sys.stderr, disable=None):
            picture = av.VideoFrame.from_ndarray(render(frame)[:h, :w], format="rgb24")
            for packet in stream.encode(picture):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    return count


def show_window(cam: SpectrobotCamera, cfg: ViewConfig) -> int:
    """A live window until it is closed (or `seconds` pass); returns the frames shown."""
    import matplotlib

    matplotlib.use("TkAgg", force=True)
    import matplotlib.pyplot as plt

    fig = plt.figure(PROG, figsize=(cfg.width_in, cfg.height_in), dpi=cfg.dpi, layout="constrained")
    image = draw(fig, cam.read_latest(), cam, cfg)
    image.set_animated(True)  # redrawn alone each frame (blitting): axes, labels and colorbar stay as drawn
    plt.show(block=False)
    fig.canvas.draw()
    fig.set_layout_engine("none")  # the layout is done; do not recompute it on every frame
    background = fig.canvas.copy_from_bbox(fig.bbox)
    ax = image.axes
    shown = 0
    deadline = None if cfg.seconds is None else time.monotonic() + cfg.seconds
    try:
        while plt.fignum_exists(fig.number) and (deadline is None or time.monotonic() < deadline):
            image.set_data(figures.to_db(cam.read(), cam.spectrogram))
            fig.canvas.restore_region(background)
            ax.draw_artist(image)
            fig.canvas.blit(ax.bbox)
            fig.canvas.flush_events()
            shown += 1
    finally:
        plt.close(fig)
    return shown


def main(argv: list[str] | None = None) -> None:
    def body() -> int:
        cfg = parse_config(ViewConfig, argv)
        window = cfg.out is None and cfg.window and has_display()
        out = cfg.out or Path("spectrobot-view.mp4" if cfg.seconds else "spectrobot-view.png")
        if out.suffix.lower() not in SUFFIXES:
            raise CliError(f"--out {str(out)!r} is invalid: give a .png or .mp4 file")
        cam = SpectrobotCamera(cfg.camera)
        cam.connect()
        try:
            if window:
                shown = show_window(cam, cfg)
                print(f"showed {shown} frames in a window ({label(cam.config)})")
            elif out.suffix.lower() == ".png":
                write_png(cam, cfg, out)
                print(f"wrote {out} ({cam.spectrogram.seconds:.2f} s of history, {label(cam.config)})")
            else:
                frames = write_video(cam, cfg, out)
                print(f"wrote {out} ({frames} frames at {cam.config.fps} fps, H.264, {label(cam.config)})")
        finally:
            cam.disconnect()
        return 0

    run_tool(PROG, body)
