"""The tactile image's axes for analyses: image rows <-> frequency in Hz, frequency bands of a chosen width,
time-frequency patches, and the time of each column.

Rows follow the image step (dsp/image.py): the band's bins, bin b spanning [b, b+1) in bin coordinate with
its frequency at b + 0.5, are area-averaged onto `height` rows, highest frequency in row 0. So continuous
row y has frequency f(y) = f_bin0 + ((height - y) * n_bins / height - 0.5) * df, the mapping spectrobot-view
draws its axis with; row r spans [r, r+1), i.e. frequencies (f(r+1), f(r)].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..dsp.spectrogram import SpectrogramSettings


def _geometry(s: SpectrogramSettings) -> tuple[float, float, int]:
    band = s.frequencies[s.band]
    return float(band[0]), s.sample_rate / s.n_fft, len(band)


def row_to_frequency(s: SpectrogramSettings, row: float | np.ndarray) -> float | np.ndarray:
    """Frequency (Hz) at continuous image row `row` (0 = the top edge, `height` = the bottom edge)."""
    f0, df, n_bins = _geometry(s)
    return f0 + ((s.height - np.asarray(row, dtype=float)) * n_bins / s.height - 0.5) * df


def frequency_to_row(s: SpectrogramSettings, f: float | np.ndarray) -> float | np.ndarray:
    """Continuous image row of frequency `f` (the inverse of row_to_frequency)."""
    f0, df, n_bins = _geometry(s)
    u = (np.asarray(f, dtype=float) - f0) / df + 0.5
    return s.height - u * s.height / n_bins


def row_spacing_hz(s: SpectrogramSettings) -> float:
    """Hz covered by one image row."""
    _, df, n_bins = _geometry(s)
    return n_bins * df / s.height


def row_centres_hz(s: SpectrogramSettings) -> np.ndarray:
    """(height,) frequency at the centre of each row, descending (row 0 is the highest)."""
    return np.asarray(row_to_frequency(s, np.arange(s.height) + 0.5))


@dataclass(frozen=True)
class Band:
    """Rows [start, stop) of the image: the rows whose centre lies in [nominal_lo, nominal_hi) Hz."""

    index: int
    start: int
    stop: int
    nominal_lo: float
    nominal_hi: float
    f_lo: float  # the rows' own edges (Hz)
    f_hi: float

    @property
    def rows(self) -> slice:
        return slice(self.start, self.stop)

    @property
    def centre(self) -> float:
        return (self.f_lo + self.f_hi) / 2.0

    def to_json(self) -> dict:
        return {"index": self.index, "rows": [self.start, self.stop], "nominal_hz": [self.nominal_lo, self.nominal_hi],
                "f_lo": self.f_lo, "f_hi": self.f_hi, "f_centre": self.centre}


def frequency_bands(s: SpectrogramSettings, width_hz: float) -> list[Band]:
    """The image's rows grouped into bands [f_min + k w, f_min + (k+1) w) Hz by their centre frequency,
    lowest band first. Raises ValueError when a band would hold no row (w narrower than a row)."""
    spacing = row_spacing_hz(s)
    if not (isinstance(width_hz, int | float) and math.isfinite(width_hz) and width_hz >= spacing):
        raise ValueError(f"band_hz={width_hz!r} is invalid: it must be at least one image row, {spacing:.4g} Hz at "
                         f"{s.sample_rate:g} S/s, n_fft {s.n_fft}, {s.height} rows over {s.f_min:g}-{s.band_max:g} Hz")
    count = max(1, math.ceil((s.band_max - s.f_min) / width_hz - 1e-9))
    which = np.clip(np.floor((row_centres_hz(s) - s.f_min) / width_hz), 0, count - 1).astype(int)
    bands = []
    for k in range(count):
        rows = np.flatnonzero(which == k)
        if len(rows) == 0:
            continue  # a partial top band narrower than a row: its frequencies belong to the band below
        start, stop = int(rows[0]), int(rows[-1]) + 1
        bands.append(Band(len(bands), start, stop, s.f_min + k * width_hz, min(s.f_min + (k + 1) * width_hz,
                          s.band_max), float(row_to_frequency(s, stop)), float(row_to_frequency(s, start))))
    return bands  # lowest frequency (the bottom rows) first


def column_groups(width: int, columns: int) -> list[slice]:
    """Image columns in groups of `columns`, oldest (left) first; the last group may be narrower."""
    if not (isinstance(columns, int) and 1 <= columns <= width):
        raise ValueError(f"patch_columns={columns!r} is invalid: it must be a whole number from 1 to the image "
                         f"width, {width}")
    return [slice(c, min(c + columns, width)) for c in range(0, width, columns)]


def column_edge_s(s: SpectrogramSettings, column: float | np.ndarray) -> float | np.ndarray:
    """Seconds before the frame of the left edge of column `column` (0 = the oldest; `width` = the right
    edge of the newest, 0 s). Each column is drawn one hop wide, over the hop of new samples it added, as
    spectrobot-view draws the time axis: its PSD window reaches one more hop back."""
    return -(s.width - np.asarray(column, dtype=float)) * s.hop / s.sample_rate
