"""spectrobot-view: the camera's live spectrogram with a frequency axis in Hz, a time axis and the dB window.

A window where a display exists (and cv2 was built with GUI support); otherwise a PNG of the image once
its history is full, or an mp4 of `--seconds N`. The spectrogram area shows the camera's frame itself,
each pixel enlarged `--scale` times (nearest neighbour), so what you see is what the policy gets.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from ..camera import SpectrobotCamera
from ..config import SpectrobotCameraConfig
from ..dsp.spectrogram import SpectrogramSettings
from . import plot
from .common import CliError, add_camera_arguments, config_from_args, run_tool

PROG = "spectrobot-view"
LEFT, RIGHT, TOP, BOTTOM = 86, 96, 44, 44  # margins around the spectrogram, in pixels
BAR_WIDTH = 16
VIDEO_SUFFIXES = {".mp4": "mp4v", ".avi": "MJPG"}


# ---- axes ----------------------------------------------------------------------------------------
def frequency_to_row(settings: SpectrogramSettings, f: float) -> float:
    """Continuous image row of frequency `f` (0 = the top edge; row r spans [r, r+1)): the frame's rows
    area-average the band's bins, highest frequency in row 0."""
    band = settings.frequencies[settings.band]
    df = settings.sample_rate / settings.n_fft
    u = (f - band[0]) / df + 0.5  # bin coordinate: bin b spans [b, b+1), its frequency at b + 0.5
    return settings.height - u * settings.height / len(band)


def frequency_ticks(settings: SpectrogramSettings, count: int = 6) -> list[tuple[float, float]]:
    """(frequency, row) of round-numbered ticks inside the image."""
    ticks = []
    for f in plot.nice_ticks(settings.f_min, settings.band_max, count):
        row = frequency_to_row(settings, f)
        if 0 <= row <= settings.height:
            ticks.append((f, row))
    return ticks


def time_ticks(settings: SpectrogramSettings, count: int = 5) -> list[tuple[float, float]]:
    """(seconds before now, column) ticks; the newest column (right edge) is 0 s."""
    span = settings.width * settings.hop / settings.sample_rate
    return [(0.0 - t, settings.width - t / span * settings.width) for t in plot.nice_ticks(0.0, span, count)]


def view_size(settings: SpectrogramSettings, scale: int) -> tuple[int, int]:
    """(width, height) of the composed view."""
    return LEFT + settings.width * scale + RIGHT, TOP + settings.height * scale + BOTTOM


def compose(frame: np.ndarray, config: SpectrobotCameraConfig, unit: str | None, scale: int = 2,
            label: str = "") -> np.ndarray:
    """The camera frame enlarged, with labelled frequency and time axes and the dB window's grey bar."""
    s = config.spectrogram_settings()
    w, h = view_size(s, scale)
    img = plot.canvas(w, h, (24, 24, 24))
    fg = (235, 235, 235)
    sw, sh = s.width * scale, s.height * scale
    img[TOP:TOP + sh, LEFT:LEFT + sw] = cv2.resize(frame, (sw, sh), interpolation=cv2.INTER_NEAREST)
    for f, row in frequency_ticks(s):
        y = round(TOP + row * scale)
        cv2.line(img, (LEFT - 6, y), (LEFT - 1, y), fg, 1)
        plot.text(img, plot.format_hz(f), LEFT - 9, y, 0.38, fg, align="right", valign="center")
    for t, col in time_ticks(s):
        x = round(LEFT + col * scale)
        cv2.line(img, (x, TOP + sh), (x, TOP + sh + 5), fg, 1)
        plot.text(img, f"{t:g} s", x, TOP + sh + 18, 0.38, fg, align="center")
    plot.text(img, "time", LEFT + sw / 2, TOP + sh + 36, 0.38, fg, align="center")
    # the dB window: a grey ramp from db_max (top) to db_min (bottom), as pixels 255..0
    bx = LEFT + sw + 14
    ramp = np.linspace(255, 0, sh).round().astype(np.uint8)
    img[TOP:TOP + sh, bx:bx + BAR_WIDTH] = ramp[:, None, None]
    plot.text(img, f"{s.db_max:g} dB", bx + BAR_WIDTH + 4, TOP, 0.38, fg, valign="top")
    plot.text(img, f"{s.db_min:g} dB", bx + BAR_WIDTH + 4, TOP + sh, 0.38, fg)
    plot.text(img, f"re 1 {unit or 'unit'}^2/Hz", bx, TOP + sh + 32, 0.33, fg)
    plot.text(img, label or "spectrobot", 8, 18, 0.45, fg)
    details = (f"{s.sample_rate / 1000:g} kS/s  n_fft {s.n_fft}  {plot.format_hz(s.f_min)}-"
               f"{plot.format_hz(s.band_max)}  {s.seconds:.2f} s  dB window [{s.db_min:g}, {s.db_max:g}]")
    plot.text(img, details + ("  BLANK" if config.blank else ""), 8, 36, 0.36, fg)
    return img


# ---- output ------------------------------------------------------------------------------------
def has_display() -> bool:
    """A screen to draw on and a cv2 that can draw there (the headless wheels cannot)."""
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return False
    gui = [line for line in cv2.getBuildInformation().splitlines() if line.strip().startswith("GUI:")]
    return bool(gui) and not gui[0].strip().endswith("NONE")


def _wait(seconds: float, desc: str) -> None:
    """Sleep `seconds` with a progress bar when that is long enough to wonder."""
    steps = max(1, round(seconds * 10))
    for _ in tqdm(range(steps), desc=desc, file=sys.stderr, leave=False, disable=None if seconds > 1 else True,
                  bar_format="{l_bar}{bar}| {elapsed}"):
        time.sleep(seconds / steps)


def write_png(cam: SpectrobotCamera, out: Path, seconds: float | None, scale: int, label: str) -> None:
    wait = seconds if seconds is not None else cam.settings.seconds + 2.0 / float(cam.config.fps or 30)
    _wait(wait, "filling the image")
    plot.save_png(out, compose(cam.read_latest(), cam.config, cam.unit, scale, label))


def write_video(cam: SpectrobotCamera, out: Path, seconds: float, scale: int, label: str) -> int:
    fps = int(cam.config.fps or 30)
    size = view_size(cam.settings, scale)
    writer = cv2.VideoWriter(str(out), cv2.VideoWriter_fourcc(*VIDEO_SUFFIXES[out.suffix.lower()]), fps, size)
    if not writer.isOpened():
        raise OSError(f"could not open a video writer for {out}")
    frames = max(1, round(seconds * fps))
    try:
        for _ in tqdm(range(frames), desc="recording", unit="frame", file=sys.stderr, disable=None):
            writer.write(compose(cam.read(), cam.config, cam.unit, scale, label))
    finally:
        writer.release()
    return frames


def show_window(cam: SpectrobotCamera, seconds: float | None, scale: int, label: str) -> None:
    name = PROG
    cv2.namedWindow(name)
    deadline = None if seconds is None else time.monotonic() + seconds
    try:
        while deadline is None or time.monotonic() < deadline:
            cv2.imshow(name, compose(cam.read(), cam.config, cam.unit, scale, label))
            key = cv2.waitKey(1) & 0xFF
            if key in (ord("q"), 27) or cv2.getWindowProperty(name, cv2.WND_PROP_VISIBLE) < 1:
                break
    finally:
        cv2.destroyWindow(name)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROG, description="Live spectrogram of a tactile source, frequency axis in Hz and the dB window "
        "shown: a window when a display exists (q or Esc closes it), otherwise a PNG, or an mp4 with --seconds.",
        epilog="examples: spectrobot-view --channel 2 --n_fft 64 --seconds 3 --out view.mp4; "
        "spectrobot-view --camera \"{type: spectrobot, source: teensy, port: /dev/ttyACM0, sensor: pzt_disk}\"")
    parser.add_argument("--seconds", type=float, default=None,
                        help="how long to show or record (window: until closed; PNG: until the image is full)")
    parser.add_argument("--out", default=None, metavar="FILE", help="write FILE (.png, .mp4 or .avi) instead of "
                        "opening a window; default without a display: spectrobot-view.png, or .mp4 with --seconds")
    parser.add_argument("--scale", type=int, default=2, help="enlarge each pixel this many times (default 2)")
    parser.add_argument("--no-window", action="store_true", help="write a file even if a display exists")
    add_camera_arguments(parser)
    return parser


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(argv)

    def body() -> int:
        if args.seconds is not None and not args.seconds > 0:
            raise CliError(f"--seconds {args.seconds!r} is invalid: it must be > 0")
        if not 1 <= args.scale <= 8:
            raise CliError(f"--scale {args.scale!r} is invalid: allowed 1..8")
        out = Path(args.out) if args.out else None
        if out is not None and out.suffix.lower() not in {".png", *VIDEO_SUFFIXES}:
            raise CliError(f"--out {args.out!r} is invalid: give a .png, .mp4 or .avi file")
        config = config_from_args(args)
        window = out is None and not args.no_window and has_display()
        if out is None and not window:
            out = Path("spectrobot-view.mp4" if args.seconds else "spectrobot-view.png")
        if out is not None:
            out.parent.mkdir(parents=True, exist_ok=True)
        cam = SpectrobotCamera(config)
        label = f"{config.source} {config.channel}" + (f" ({config.sensor})" if config.sensor else "")
        cam.connect()
        try:
            if window:
                show_window(cam, args.seconds, args.scale, label)
            elif out.suffix.lower() == ".png":
                write_png(cam, out, args.seconds, args.scale, label)
                print(f"wrote {out} ({cam.settings.seconds:.2f} s of history, {label})")
            else:
                frames = write_video(cam, out, args.seconds or cam.settings.seconds, args.scale, label)
                print(f"wrote {out} ({frames} frames at {config.fps} fps, {label})")
        finally:
            cam.disconnect()
        return 0

    run_tool(PROG, body)
