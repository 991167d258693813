"""Offline rendering: the camera's image (and its PSD) for an array of samples, by the one definition.

`render_spectrogram` of a stream's samples equals the live camera's frame of the same samples, byte for
byte; tests and tools use it as the reference.
"""

from __future__ import annotations

import numpy as np

from .image import ColumnImager
from .spectrogram import SpectrogramSettings, column_segments, psd_columns


def spectrogram_psd(samples: np.ndarray, sample_rate: float, **settings) -> tuple[np.ndarray, np.ndarray]:
    """`(frequencies, psd)` of exactly the columns and bins the image of `samples` shows.

    `psd` has shape (bins, columns), frequencies ascending, columns oldest first (at most `width`
    columns; fewer while the array is shorter than one history).
    """
    s = SpectrogramSettings(sample_rate=sample_rate, **settings)
    x = np.asarray(samples, dtype=np.float64)
    if x.ndim != 1:
        raise ValueError(f"samples must be 1-D, got shape {x.shape}")
    total = s.complete_columns(len(x))
    shown = min(total, s.width)
    psd = psd_columns(column_segments(x, s, total - shown, shown), s) if shown else np.empty((0, 0))
    return s.frequencies[s.band], psd.reshape(shown, -1).T


def render_spectrogram(samples: np.ndarray, sample_rate: float, **settings) -> np.ndarray:
    """The camera image (height, width, 3) uint8 for the newest full history of a 1-D sample array.

    NaN samples stand for lost ones: every column touching one is black, as the camera draws a gap.
    """
    s = SpectrogramSettings(sample_rate=sample_rate, **settings)
    _, psd = spectrogram_psd(samples, sample_rate, **settings)
    imager = ColumnImager(s)
    pixels = np.zeros((s.height, s.width), dtype=np.uint8)
    if psd.shape[1]:
        pixels[:, s.width - psd.shape[1]:] = imager.columns(psd.T)
    return imager.to_rgb(pixels)
