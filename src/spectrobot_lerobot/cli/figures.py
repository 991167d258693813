"""Plotting shared by the tools, with matplotlib: a camera frame as a spectrogram with its axes in Hz and
seconds and its dB window as a colorbar.

The frame is drawn pixel for pixel (nearest neighbour, no resampling), its grey levels mapped back to the dB
they stand for: pixel p is db_min + p / 255 * (db_max - db_min). Figures for files are plain matplotlib
Figures rendered by Agg (no GUI backend, display or not); only spectrobot-view's live window uses pyplot.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.image import AxesImage
from matplotlib.ticker import FuncFormatter, MultipleLocator

from ..dsp.spectrogram import SpectrogramSettings

DB_TICK = 10.0  # the colorbar is ticked every 10 dB


def extent(settings: SpectrogramSettings) -> tuple[float, float, float, float]:
    """(left, right, bottom, top) of the image in (seconds before now, Hz): the newest column ends at 0 s;
    the rows span the band's bins from half a bin below the lowest to half a bin above the highest."""
    band = settings.frequencies[settings.band]
    df = settings.sample_rate / settings.n_fft
    span = settings.width * settings.hop / settings.sample_rate
    return -span, 0.0, float(band[0] - df / 2), float(band[-1] + df / 2)


def to_db(frame: np.ndarray, settings: SpectrogramSettings) -> np.ndarray:
    """The grey levels of a frame (any channel, they are equal) as the dB values they quantise."""
    grey = frame[:, :, 0] if frame.ndim == 3 else frame
    return settings.db_min + grey.astype(np.float32) / 255.0 * (settings.db_max - settings.db_min)


def hz_formatter() -> FuncFormatter:
    return FuncFormatter(lambda f, _: f"{f / 1000:g} k" if abs(f) >= 1000 else f"{f:g}")


def show_spectrogram(ax: Axes, frame: np.ndarray, settings: SpectrogramSettings, unit: str | None,
                     cmap: str = "gray", colorbar: bool = True, title: str | None = None) -> AxesImage:
    """Draw `frame` on `ax` with a time axis (s), a frequency axis (Hz) and a dB colorbar."""
    image = ax.imshow(to_db(frame, settings), cmap=cmap, vmin=settings.db_min, vmax=settings.db_max,
                      extent=extent(settings), origin="upper", aspect="auto", interpolation="nearest")
    ax.set_xlabel("time (s, 0 = newest column)")
    ax.set_ylabel("frequency (Hz)")
    ax.yaxis.set_major_formatter(hz_formatter())
    if title:
        ax.set_title(title, fontsize=9)
    if colorbar:
        bar = ax.figure.colorbar(image, ax=ax, pad=0.02)
        bar.locator = MultipleLocator(DB_TICK)
        bar.update_ticks()
        bar.set_label(f"PSD, dB re 1 {unit or 'unit'}\u00b2/Hz")
    return image


def settings_line(settings: SpectrogramSettings) -> str:
    return (f"{settings.sample_rate / 1000:g} kS/s, n_FFT {settings.n_fft}, {settings.f_min:g}-"
            f"{settings.band_max:g} Hz, {settings.seconds:.2f} s per image, dB window "
            f"[{settings.db_min:g}, {settings.db_max:g}]")


def figure(width_in: float = 7.0, height_in: float = 4.5, dpi: int = 100) -> Figure:
    fig = Figure(figsize=(width_in, height_in), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=fig.dpi)
    return path


def rgb(fig: Figure) -> np.ndarray:
    """The rendered figure as an (h, w, 3) uint8 array (for video)."""
    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[:, :, :3].copy()


def nice_limits(lo: float, hi: float, step: float = 10.0) -> tuple[float, float]:
    return math.floor(lo / step) * step, math.ceil(hi / step) * step
