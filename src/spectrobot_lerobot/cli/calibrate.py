"""spectrobot-calibrate: record a task motion, measure levels per band, suggest the dB window.

The levels are exactly what the camera's pixels quantise: each column's PSD (the camera's definition),
in dB, area-averaged onto the image rows (the camera's own image step, `ColumnImager.levels_db`). The
suggested window puts `db_max` where at most `clip` of those levels would saturate at 255, and `db_min`
where at most `floor_clip` would be black. The two fractions differ on purpose: a saturated impact loses
information, while a black pixel is only a noise-floor fluctuation below the window (the floor itself
stays visible as dark grey).

    spectrobot-calibrate --camera.source.type=teensy --camera.source.port=/dev/ttyACM0 \
        --camera.sensor=pzt_disk --seconds=20
"""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from ..config import SpectrobotCameraConfig
from ..dsp.decimate import decimate
from ..dsp.image import ColumnImager
from ..dsp.spectrogram import SpectrogramSettings, column_segments, psd_columns
from ..frames import sample_scaling
from ..sources.base import SampleBlock, Subscription, acquire_source, check_rate, release_source
from . import figures
from .common import CliError, config_mapping, flow, parse_config, run_tool

PROG = "spectrobot-calibrate"
CHUNK_COLUMNS = 1024  # bounds memory on long, fast recordings
SILENCE_S = 5.0


@dataclass
class CalibrateConfig:
    camera: SpectrobotCameraConfig = field(default_factory=SpectrobotCameraConfig)  # the camera to calibrate
    seconds: float = 10.0  # how long to record (do the task motion meanwhile)
    clip: float = 1e-4  # largest fraction of pixels allowed to saturate at 255
    floor_clip: float = 0.01  # largest fraction of pixels allowed below db_min (black)
    bands: int = 8  # frequency bands in the report
    out: Path = Path("calibration.png")  # the plot; the numbers go next to it as .json

    def __post_init__(self) -> None:
        if not (isinstance(self.seconds, int | float) and 0 < self.seconds <= 3600):
            raise ValueError(f"seconds={self.seconds!r} is invalid: allowed (0, 3600]")
        for name in ("clip", "floor_clip"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and 0 < value < 0.5):
                raise ValueError(f"{name}={value!r} is invalid: it must be in (0, 0.5)")
        if not (isinstance(self.bands, int) and 1 <= self.bands <= 64):
            raise ValueError(f"bands={self.bands!r} is invalid: allowed 1..64")


# ---- recording -----------------------------------------------------------------------------------
def record(config: SpectrobotCameraConfig, seconds: float, progress: bool = True) -> tuple[np.ndarray, str, int]:
    """`seconds` of samples from the camera's source and channel, converted and decimated as the camera
    does it: (samples at the spectrogram's rate, NaN where lost; unit; lost source samples). With several
    `channels` the first one (the image's R plane) is calibrated."""
    want = int(round(seconds * config.sample_rate))
    source = acquire_source(config.source.spec(), config.source.source_class())
    try:
        sub = source.subscribe(config.channel_list[0], config.source.channel_options(), max_seconds=seconds + 5.0)
        try:
            check_rate(sub, config.sample_rate, source.name)
            blocks = _collect(sub, source.name, want, progress)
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
    if scale is not None:
        x = x / scale
    if config.decimate > 1:  # the camera's own decimator: the levels are what its pixels see
        x = decimate(x, config.decimate)[0]  # a NaN (lost) input makes NaN outputs, never bridged
    return x, unit, lost


def _collect(sub: Subscription, name: str, want: int, progress: bool) -> list[SampleBlock]:
    blocks: list[SampleBlock] = []
    have, last = 0, time.monotonic()
    with tqdm(total=want / sub.sample_rate, unit="s", desc="recording", file=sys.stderr,
              disable=None if progress else True, bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} s") as bar:
        while have < want:
            new = sub.read(timeout=0.5)
            if not new:
                if time.monotonic() - last > SILENCE_S:
                    raise TimeoutError(f"{name}: no samples for {SILENCE_S:g} s (is the device streaming?)")
                continue
            last = time.monotonic()
            blocks += new
            have = blocks[-1].end_index - blocks[0].first_index
            bar.update(min(have, want) / sub.sample_rate - bar.n)
    return blocks


# ---- analysis -------------------------------------------------------------------------------------
def pixel_levels(x: np.ndarray, settings: SpectrogramSettings) -> np.ndarray:
    """(columns, height) levels in dB that the camera's pixels quantise (column 0 = lowest frequency
    here); columns touching lost samples are dropped."""
    n_cols = settings.complete_columns(len(x))
    imager = ColumnImager(settings)
    out = []
    for first in range(0, n_cols, CHUNK_COLUMNS):
        psd = psd_columns(column_segments(x, settings, first, min(CHUNK_COLUMNS, n_cols - first)), settings)
        levels = imager.levels_db(psd)[:, ::-1]
        out.append(levels[~np.isnan(levels).any(axis=1)])
    return np.concatenate(out) if out else np.empty((0, settings.height))


def row_frequencies(settings: SpectrogramSettings) -> np.ndarray:
    """Centre frequency of each image row, lowest first."""
    f = settings.frequencies[settings.band]
    step = len(f) / settings.height
    centre_bin = (np.arange(settings.height) + 0.5) * step - 0.5
    df = f[1] - f[0] if len(f) > 1 else 0.0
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
def draw_calibration(result: dict[str, Any], unit: str, path: Path) -> tuple[float, float]:
    """Write the figure: the level histogram with both windows, and floor and peak per band; returns the
    histogram's dB range."""
    v = result["levels"].ravel()
    s, c = result["suggested"], result["current"]
    lo, hi = figures.nice_limits(min(v.min(), s["db_min"], c["db_min"]), max(v.max(), s["db_max"], c["db_max"]))
    fig = figures.figure(8.0, 6.0)
    top, bottom = fig.subplots(2, 1, height_ratios=(3, 2))
    top.hist(v, bins=max(10, round((hi - lo) * 2)), range=(lo, hi), color="0.55", log=True,
             label=f"pixel levels ({result['columns']} columns)")
    for (name, w), style in ((("current", c), "--"), (("suggested", s), "-")):
        color = "tab:blue" if name == "current" else "tab:red"
        for edge in ("db_min", "db_max"):
            top.axvline(w[edge], color=color, linestyle=style, linewidth=1.5,
                        label=f"{name} window [{w['db_min']:g}, {w['db_max']:g}] dB" if edge == "db_min" else None)
    top.set_xlim(lo, hi)
    top.set_xlabel(f"level, dB re 1 {unit}\u00b2/Hz")
    top.set_ylabel("pixels (log scale)")
    top.legend(fontsize=8, loc="upper right")
    top.set_title("Levels the camera's pixels quantise, and the dB window", fontsize=10)
    bands = result["bands"]
    centres = [(b["f_low"] + b["f_high"]) / 2 for b in bands]
    width = (bands[0]["f_high"] - bands[0]["f_low"]) * 0.6 if bands else 1.0
    bottom.bar(centres, [b["peak_db"] - b["floor_db"] for b in bands], bottom=[b["floor_db"] for b in bands],
               width=width, color="0.8", label="floor (median) to peak")
    bottom.plot(centres, [b["floor_db"] for b in bands], "o", color="tab:blue", label="floor (median)")
    bottom.plot(centres, [b["peak_db"] for b in bands], "o", color="tab:red", label="peak")
    for edge in (s["db_min"], s["db_max"]):
        bottom.axhline(edge, color="tab:red", linewidth=1, linestyle=":")
    bottom.xaxis.set_major_formatter(figures.hz_formatter())
    bottom.set_xlabel("frequency band (Hz)")
    bottom.set_ylabel(f"dB re 1 {unit}\u00b2/Hz")
    bottom.legend(fontsize=8, loc="upper right")
    figures.save(fig, path)
    return float(lo), float(hi)


# ---- the tool ----------------------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> None:
    def body() -> int:
        cfg = parse_config(CalibrateConfig, argv)
        settings = cfg.camera.spectrogram_settings()
        x, unit, lost = record(cfg.camera, cfg.seconds)
        result = analyse(x, settings, cfg.clip, cfg.floor_clip, cfg.bands)
        axis = draw_calibration(result, unit, cfg.out)
        suggested = {**config_mapping(cfg.camera), "db_min": result["suggested"]["db_min"],
                     "db_max": result["suggested"]["db_max"]}
        summary = {k: v for k, v in result.items() if k != "levels"}
        summary.update(unit=unit, seconds=cfg.seconds, lost_samples=lost, clip=cfg.clip, floor_clip=cfg.floor_clip,
                       camera=suggested, plot=str(cfg.out), plot_db_range=list(axis))
        cfg.out.with_suffix(".json").write_text(json.dumps(summary, indent=2) + "\n")
        _print(summary, settings)
        return 0

    run_tool(PROG, body)


def _print(summary: dict[str, Any], settings: SpectrogramSettings) -> None:
    unit = summary["unit"]
    print(f"recorded {summary['seconds']:g} s, {summary['columns']} columns at n_fft={settings.n_fft} "
          f"({settings.sample_rate:g} S/s), {summary['lost_samples']} samples lost; levels in dB re 1 {unit}^2/Hz")
    print(f"{'band':>22}  {'floor':>7}  {'peak':>7}")
    for b in summary["bands"]:
        band = f"{b['f_low']:g} - {b['f_high']:g} Hz"
        print(f"{band:>22}  {b['floor_db']:7.1f}  {b['peak_db']:7.1f}")
    print(f"{'all':>22}  {summary['floor_db']:7.1f}  {summary['peak_db']:7.1f}")
    for name in ("current", "suggested"):
        w = summary[name]
        print(f"{name:>9} window [{w['db_min']:g}, {w['db_max']:g}] dB: {100 * w['clipped']['below']:.2f}% "
              f"black, {100 * w['clipped']['above']:.2f}% saturated")
    print(f"camera: {flow(summary['camera'])}")
    print(f"wrote {summary['plot']} and {Path(summary['plot']).with_suffix('.json')}")
