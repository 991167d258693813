"""spectrobot-calibrate: record a task motion, measure levels per band, suggest the dB window.

The levels are exactly what the camera's pixels quantise: each column's PSD (the camera's definition),
in dB, area-averaged onto the image rows. The suggested window puts `db_max` where at most `--clip` of
those pixel levels would saturate at 255, and `db_min` where at most `--floor-clip` would be black. The
two fractions differ on purpose: a saturated impact loses information, while a black pixel is only a
noise-floor fluctuation below the window (the floor itself stays visible as dark grey).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from tqdm import tqdm

from ..camera import RATE_TOLERANCE
from ..config import SpectrobotCameraConfig
from ..dsp.image import PSD_FLOOR, area_weights
from ..dsp.spectrogram import SpectrogramSettings, column_segments, psd_columns
from ..errors import SourceConfigError
from ..frames import sample_scaling
from ..sources.base import acquire_source, release_source, source_class
from . import plot
from .common import CliError, add_camera_arguments, config_from_args, config_mapping, run_tool, yaml_flow

PROG = "spectrobot-calibrate"
CHUNK_COLUMNS = 1024  # bounds memory on long, fast recordings


# ---- recording -----------------------------------------------------------------------------------
def record(config: SpectrobotCameraConfig, seconds: float, progress: bool = True) -> tuple[np.ndarray, str, int]:
    """`seconds` of samples from the camera's source and channel, converted as the camera converts them:
    (samples, NaN where lost; unit; lost sample count)."""
    cls = source_class(config.source)
    spec, channel, options = cls.spec_for(config.settings())
    want = int(round(seconds * config.sample_rate))
    source = acquire_source(spec, cls)
    try:
        sub = source.subscribe(channel, options, max_seconds=seconds + 5.0)
        try:
            if abs(sub.sample_rate - config.sample_rate) > RATE_TOLERANCE * config.sample_rate:
                raise SourceConfigError(f"{spec.kind} {spec.address}: the device delivers {sub.sample_rate:g} S/s "
                                        f"on {sub.channel.name!r} but sample_rate={config.sample_rate:g} was "
                                        f"configured; set sample_rate: {sub.sample_rate:g}")
            blocks = _collect(sub, want, progress)
        finally:
            source.unsubscribe(sub)
    finally:
        release_source(source)
    scale, unit = sample_scaling(config, sub.unit)
    first = blocks[0].first_index
    x = np.full(want, np.nan)
    for b in blocks:
        lo, hi = b.first_index - first, min(b.end_index - first, want)
        if lo < want:
            x[lo:hi] = b.data[: hi - lo]
    lost = int(np.isnan(x).sum())
    return (x if scale is None else x / scale), unit, lost


def _collect(sub: Any, want: int, progress: bool) -> list[Any]:
    blocks, have, last = [], 0, time.monotonic()
    with tqdm(total=want / sub.sample_rate, unit="s", desc="recording", file=sys.stderr,
              disable=None if progress else True, bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} s") as bar:
        while have < want:
            new = sub.read(timeout=0.5)
            if not new:
                if time.monotonic() - last > 5.0:
                    raise TimeoutError(f"{sub.source.name}: no samples for 5 s (is the device streaming?)")
                continue
            last = time.monotonic()
            blocks += new
            have = blocks[-1].end_index - blocks[0].first_index
            bar.update(min(have, want) / sub.sample_rate - bar.n)
    return blocks


# ---- analysis -------------------------------------------------------------------------------------
def pixel_levels(x: np.ndarray, settings: SpectrogramSettings) -> np.ndarray:
    """(columns, height) levels in dB that the camera's pixels quantise (row 0 = lowest frequency here);
    columns touching lost samples are dropped."""
    n_cols = settings.complete_columns(len(x))
    n_bins = settings.band.stop - settings.band.start
    index, weight = area_weights(n_bins, settings.height)
    out = []
    for first in range(0, n_cols, CHUNK_COLUMNS):
        psd = psd_columns(column_segments(x, settings, first, min(CHUNK_COLUMNS, n_cols - first)), settings)
        db = 10.0 * np.log10(np.maximum(psd, PSD_FLOOR))
        levels = np.einsum("crj,rj->cr", db[:, index], weight)
        out.append(levels[~np.isnan(levels).any(axis=1)])
    return np.concatenate(out) if out else np.empty((0, settings.height))


def row_frequencies(settings: SpectrogramSettings) -> np.ndarray:
    """Centre frequency of each image row, lowest first."""
    f = settings.frequencies[settings.band]
    n_bins = len(f)
    step = n_bins / settings.height
    centre_bin = (np.arange(settings.height) + 0.5) * step - 0.5
    df = f[1] - f[0] if n_bins > 1 else 0.0
    return f[0] + centre_bin * df


def suggest_window(levels: np.ndarray, clip: float, floor_clip: float) -> tuple[float, float]:
    """Whole-dB window with at most `clip` of the levels above db_max and `floor_clip` below db_min."""
    v = levels.ravel()
    db_max = math.ceil(float(np.quantile(v, 1.0 - clip)))
    db_min = math.floor(float(np.quantile(v, floor_clip)))
    return float(min(db_min, db_max - 1)), float(db_max)


def analyse(x: np.ndarray, settings: SpectrogramSettings, clip: float, floor_clip: float,
            bands: int) -> dict[str, Any]:
    levels = pixel_levels(x, settings)
    if not len(levels):
        raise CliError(f"the recording is shorter than one FFT window (n_fft={settings.n_fft}); record longer")
    db_min, db_max = suggest_window(levels, clip, floor_clip)
    rows_f = row_frequencies(settings)
    edges = np.linspace(settings.f_min, settings.band_max, bands + 1)
    per_band = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        rows = (rows_f >= lo) & (rows_f < hi) if hi < edges[-1] else (rows_f >= lo)
        if not rows.any():
            continue
        v = levels[:, rows]
        per_band.append({"f_low": float(lo), "f_high": float(hi), "floor_db": float(np.median(v)),
                         "peak_db": float(v.max())})
    v = levels.ravel()

    def clipped(lo: float, hi: float) -> dict[str, float]:
        return {"below": float(np.mean(v < lo)), "above": float(np.mean(v > hi))}

    return {"columns": int(len(levels)), "floor_db": float(np.median(v)), "peak_db": float(v.max()),
            "suggested": {"db_min": db_min, "db_max": db_max, "clipped": clipped(db_min, db_max)},
            "current": {"db_min": settings.db_min, "db_max": settings.db_max,
                        "clipped": clipped(settings.db_min, settings.db_max)},
            "bands": per_band, "levels": levels}


# ---- the figure -------------------------------------------------------------------------------------
PLOT_W, PLOT_H = 820, 560
HIST = (70, 50, 790, 300)  # x0, y0, x1, y1 of the histogram's plot area
BANDS = (70, 370, 790, 520)


def hist_x(db: float, lo: float, hi: float) -> int:
    x0, _, x1, _ = HIST
    return round(x0 + (db - lo) / (hi - lo) * (x1 - x0))


def draw_calibration(result: dict[str, Any], unit: str) -> tuple[np.ndarray, tuple[float, float]]:
    """(BGR image, the dB range of its x axis): the level histogram with both windows, and per-band
    floor and peak."""
    v = result["levels"].ravel()
    s, c = result["suggested"], result["current"]
    lo = math.floor(min(v.min(), s["db_min"], c["db_min"]) / 10) * 10
    hi = math.ceil(max(v.max(), s["db_max"], c["db_max"]) / 10) * 10
    img = plot.canvas(PLOT_W, PLOT_H)
    x0, y0, x1, y1 = HIST
    plot.text(img, f"pixel levels, dB re 1 {unit}^2/Hz ({result['columns']} columns)", x0, 24, 0.5)
    counts, edges = np.histogram(v, bins=max(10, round((hi - lo) * 2)), range=(lo, hi))
    top = math.log10(counts.max() + 1)
    for k, n in enumerate(counts):
        if n:
            h = math.log10(n + 1) / top * (y1 - y0)
            cv2.rectangle(img, (hist_x(edges[k], lo, hi), round(y1 - h)), (hist_x(edges[k + 1], lo, hi), y1),
                          (150, 150, 150), cv2.FILLED)
    for t in plot.nice_ticks(lo, hi, 8):
        plot.text(img, f"{t:g}", hist_x(t, lo, hi), y1 + 16, 0.35, align="center")
    cv2.line(img, (x0, y1), (x1, y1), plot.INK, 1)
    plot.text(img, "count (log scale)", x0, 42, 0.35)
    for db, color in ((c["db_min"], plot.SECOND), (c["db_max"], plot.SECOND)):
        plot.dashed_vline(img, hist_x(db, lo, hi), y0, y1, color)
    for db in (s["db_min"], s["db_max"]):
        x = hist_x(db, lo, hi)
        cv2.line(img, (x, y0), (x, y1), plot.ACCENT, 2)
    plot.text(img, f"suggested [{s['db_min']:g}, {s['db_max']:g}] dB", x1, 20, 0.4, plot.ACCENT, align="right")
    plot.text(img, f"current [{c['db_min']:g}, {c['db_max']:g}] dB (dashed)", x1, 38, 0.4, plot.SECOND,
              align="right")
    # per band: floor (median) and peak
    bx0, by0, bx1, by1 = BANDS
    plot.text(img, "per band: floor (median level) and peak", bx0, by0 - 14, 0.45)

    def y_of(db: float) -> int:
        return round(by1 - (db - lo) / (hi - lo) * (by1 - by0))

    for db, color in ((s["db_min"], plot.ACCENT), (s["db_max"], plot.ACCENT)):
        plot.dashed_hline(img, bx0, bx1, y_of(db), color)
    bands = result["bands"]
    slot = (bx1 - bx0) / max(len(bands), 1)
    for i, b in enumerate(bands):
        cx = round(bx0 + (i + 0.5) * slot)
        cv2.line(img, (cx, y_of(b["floor_db"])), (cx, y_of(b["peak_db"])), (150, 150, 150), 6)
        cv2.circle(img, (cx, y_of(b["floor_db"])), 4, plot.SECOND, cv2.FILLED)
        cv2.circle(img, (cx, y_of(b["peak_db"])), 4, plot.ACCENT, cv2.FILLED)
        plot.text(img, plot.format_hz(b["f_low"]), cx, by1 + 16, 0.33, align="center")
    for t in plot.nice_ticks(lo, hi, 4):
        plot.text(img, f"{t:g}", bx0 - 6, y_of(t), 0.33, align="right", valign="center")
    cv2.line(img, (bx0, by1), (bx1, by1), plot.INK, 1)
    return img, (float(lo), float(hi))


# ---- the tool ----------------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROG, description="Record N seconds from a tactile source while you do the task motion, report the "
        "noise floor and peak level per frequency band, and suggest db_min/db_max for the camera.",
        epilog="example: spectrobot-calibrate --source opendaq --connection daq.nd://192.168.1.20 "
        "--channel AI0 --sensor iepe_dragonfly --seconds 20")
    parser.add_argument("--seconds", type=float, default=10.0, help="recording length (default 10)")
    parser.add_argument("--clip", type=float, default=1e-4,
                        help="largest fraction of pixels allowed to saturate at 255 (default 0.0001)")
    parser.add_argument("--floor-clip", type=float, default=0.01,
                        help="largest fraction of pixels allowed below db_min, drawn black (default 0.01)")
    parser.add_argument("--bands", type=int, default=8, help="frequency bands in the report (default 8)")
    parser.add_argument("--out", default="calibration.png", metavar="PNG", help="histogram plot (default "
                        "calibration.png); the numbers go next to it as .json")
    add_camera_arguments(parser)
    return parser


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(argv)

    def body() -> int:
        if not args.seconds > 0:
            raise CliError(f"--seconds {args.seconds!r} is invalid: it must be > 0")
        for name in ("clip", "floor_clip"):
            if not 0 < getattr(args, name) < 0.5:
                raise CliError(f"--{name.replace('_', '-')} {getattr(args, name)!r} is invalid: it must be in "
                               "(0, 0.5)")
        if not 1 <= args.bands <= 64:
            raise CliError(f"--bands {args.bands!r} is invalid: allowed 1..64")
        config = config_from_args(args)
        settings = config.spectrogram_settings()
        x, unit, lost = record(config, args.seconds)
        result = analyse(x, settings, args.clip, args.floor_clip, args.bands)
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        img, axis = draw_calibration(result, unit)
        plot.save_png(out, img)
        suggested = {**config_mapping(config), "db_min": result["suggested"]["db_min"],
                     "db_max": result["suggested"]["db_max"]}
        summary = {k: v for k, v in result.items() if k != "levels"}
        summary.update(unit=unit, seconds=args.seconds, lost_samples=lost, clip=args.clip,
                       floor_clip=args.floor_clip, camera=suggested, plot=str(out), plot_db_range=list(axis))
        out.with_suffix(".json").write_text(json.dumps(summary, indent=2) + "\n")
        _print(summary, settings)
        return 0

    run_tool(PROG, body)


def _print(summary: dict[str, Any], settings: SpectrogramSettings) -> None:
    unit = summary["unit"]
    print(f"recorded {summary['seconds']:g} s, {summary['columns']} columns at n_fft={settings.n_fft} "
          f"({settings.sample_rate:g} S/s), {summary['lost_samples']} samples lost; levels in dB re 1 {unit}^2/Hz")
    print(f"{'band':>22}  {'floor':>7}  {'peak':>7}")
    for b in summary["bands"]:
        band = f"{plot.format_hz(b['f_low'])} - {plot.format_hz(b['f_high'])}"
        print(f"{band:>22}  {b['floor_db']:7.1f}  {b['peak_db']:7.1f}")
    print(f"{'all':>22}  {summary['floor_db']:7.1f}  {summary['peak_db']:7.1f}")
    for name in ("current", "suggested"):
        w = summary[name]
        print(f"{name:>9} window [{w['db_min']:g}, {w['db_max']:g}] dB: {100 * w['clipped']['below']:.2f}% "
              f"black, {100 * w['clipped']['above']:.2f}% saturated")
    print(f"camera: {yaml_flow(summary['camera'])}")
    print(f"wrote {summary['plot']} and {Path(summary['plot']).with_suffix('.json')}")
