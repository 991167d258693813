"""Offline rendering: the camera's image (and its PSD) for an array of samples, by the one definition.

`render_spectrogram` of a stream's samples equals the live camera's frame of the same samples, byte for
byte; tests and tools use it as the reference. The keyword defaults are SpectrogramSettings' own.
"""

from __future__ import annotations

import numpy as np

from .image import ColumnImager
from .spectrogram import SpectrogramSettings, column_segments, psd_columns

_D = SpectrogramSettings  # the defaults, written once there


def _settings(sample_rate: float, n_fft: int, f_min: float, f_max: float | None, db_min: float, db_max: float,
              window: str, tukey_alpha: float, width: int, height: int) -> SpectrogramSettings:
    return SpectrogramSettings(sample_rate=sample_rate, n_fft=n_fft, f_min=f_min, f_max=f_max, db_min=db_min,
                               db_max=db_max, window=window, tukey_alpha=tukey_alpha, width=width, height=height)


def spectrogram_psd(samples: np.ndarray, sample_rate: float, *, n_fft: int = _D.n_fft, f_min: float = _D.f_min,
                    f_max: float | None = _D.f_max, db_min: float = _D.db_min, db_max: float = _D.db_max,
                    window: str = _D.window, tukey_alpha: float = _D.tukey_alpha, width: int = _D.width,
                    height: int = _D.height) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The PSD of exactly the columns and bins the image of `samples` shows, with both axes (as
    `scipy.signal.spectrogram` returns them: frequencies, times, PSD).

    Parameters
    ----------
    samples : ndarray, shape (n,)
        One channel, oldest first, in the source's unit.
    sample_rate : float
        S/s of `samples`.
    n_fft, f_min, f_max, db_min, db_max, window, tukey_alpha, width, height
        The spectrogram settings (SpectrogramSettings; f_min/f_max in Hz, f_max None: Nyquist).

    Returns
    -------
    frequencies : ndarray, shape (bins,)
        Hz, ascending: the FFT bins inside [f_min, f_max].
    times : ndarray, shape (columns,)
        s from the first sample to the centre of each column's segment, oldest first (scipy's `t`).
    psd : ndarray, shape (bins, columns)
        One-sided PSD in unit^2/Hz, columns oldest first: at most `width`, fewer while `samples` is shorter
        than one image history (n_fft + (width - 1) * n_fft / 2 samples).
    """
    s = _settings(sample_rate, n_fft, f_min, f_max, db_min, db_max, window, tukey_alpha, width, height)
    x = np.asarray(samples, dtype=np.float64)
    if x.ndim != 1:
        raise ValueError(f"samples must be 1-D, got shape {x.shape}")
    total = s.complete_columns(len(x))
    shown = min(total, s.width)
    psd = psd_columns(column_segments(x, s, total - shown, shown), s) if shown else np.empty((0, 0))
    times = (np.arange(total - shown, total) * s.hop + s.n_fft / 2) / s.sample_rate
    return s.frequencies[s.band], times, psd.reshape(shown, -1).T


def render_spectrogram(samples: np.ndarray, sample_rate: float, *, n_fft: int = _D.n_fft, f_min: float = _D.f_min,
                       f_max: float | None = _D.f_max, db_min: float = _D.db_min, db_max: float = _D.db_max,
                       window: str = _D.window, tukey_alpha: float = _D.tukey_alpha, width: int = _D.width,
                       height: int = _D.height, with_times: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """The camera image for the newest full history of a 1-D sample array.

    Parameters
    ----------
    samples : ndarray, shape (n,)
        One channel, oldest first, in the source's unit. NaN stands for a lost sample: every column
        touching one is black, as the camera draws a gap.
    sample_rate : float
        S/s of `samples`.
    n_fft, f_min, f_max, db_min, db_max, window, tukey_alpha, width, height
        The spectrogram settings (SpectrogramSettings; db_min/db_max in dB re 1 unit^2/Hz).
    with_times : bool
        Also return the image's time axis.

    Returns
    -------
    image : ndarray, shape (height, width, 3), uint8
        Grey replicated to 3 planes; lowest frequency in the bottom row, newest column on the right
        (columns before the array's start black).
    times : ndarray, shape (width,), only with `with_times`
        s from the first sample to the centre of each column's segment, oldest first (<= 0 for the
        black columns before the array's start; spectrogram_psd's `times` for the others).
    """
    s = _settings(sample_rate, n_fft, f_min, f_max, db_min, db_max, window, tukey_alpha, width, height)
    _, _, psd = spectrogram_psd(samples, sample_rate, n_fft=n_fft, f_min=f_min, f_max=f_max, db_min=db_min,
                             db_max=db_max, window=window, tukey_alpha=tukey_alpha, width=width, height=height)
    imager = ColumnImager(s)
    pixels = np.zeros((s.height, s.width), dtype=np.uint8)
    if psd.shape[1]:
        pixels[:, s.width - psd.shape[1]:] = imager.columns(psd.T)
    image = imager.to_rgb(pixels)
    if not with_times:
        return image
    total = s.complete_columns(len(np.asarray(samples)))
    return image, (np.arange(total - s.width, total) * s.hop + s.n_fft / 2) / s.sample_rate
