"""The one definition of the tactile spectrogram: settings, geometry, PSD columns, offline rendering.

PSD columns are exactly `scipy.signal.spectrogram(x, fs, window, nperseg=n_fft, noverlap=n_fft//2,
detrend='constant', scaling='density')` (one-sided, unit^2/Hz). Column k covers samples
[k*hop, k*hop + n_fft) of the stream, hop = n_fft/2, so a live stream and an offline array of the same
samples share one grid. The image shows the newest `width` complete columns.

Byte-for-byte agreement between streaming and offline rests on every step being batch-invariant:
numpy's FFT transforms each row on its own, and the image step (image.py) uses elementwise ops only.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.signal import get_window

WINDOWS = ("tukey", "hann")
N_FFT_RANGE = (16, 65536)


def _is_power_of_two(n: int) -> bool:
    return n > 0 and n & (n - 1) == 0


@dataclass(frozen=True)
class SpectrogramSettings:
    """Everything that defines the image for a stream of `sample_rate` S/s."""

    sample_rate: float = 20_000.0
    n_fft: int = 512
    f_min: float = 0.0
    f_max: float | None = None  # None: Nyquist
    db_min: float = -110.0
    db_max: float = -40.0
    window: str = "tukey"
    tukey_alpha: float = 0.25
    width: int = 224
    height: int = 224

    def __post_init__(self) -> None:
        for problem in settings_problems(self.__dict__):
            raise ValueError(problem)

    # ---- geometry ----------------------------------------------------------------------------
    @property
    def nyquist(self) -> float:
        return self.sample_rate / 2.0

    @property
    def band_max(self) -> float:
        return self.nyquist if self.f_max is None else float(self.f_max)

    @property
    def hop(self) -> int:
        return self.n_fft // 2

    @property
    def history(self) -> int:
        """Samples behind one full image: n_fft + (width - 1) * hop."""
        return self.n_fft + (self.width - 1) * self.hop

    @property
    def seconds(self) -> float:
        """Temporal context of one image."""
        return self.history / self.sample_rate

    @cached_property
    def frequencies(self) -> np.ndarray:
        """All one-sided FFT bin frequencies (as scipy reports them)."""
        return np.fft.rfftfreq(self.n_fft, d=1.0 / self.sample_rate)

    @cached_property
    def band(self) -> slice:
        """The bins inside [f_min, f_max]."""
        f = self.frequencies
        inside = np.flatnonzero((f >= self.f_min) & (f <= self.band_max))
        return slice(int(inside[0]), int(inside[-1]) + 1)

    @cached_property
    def window_values(self) -> np.ndarray:
        spec = ("tukey", self.tukey_alpha) if self.window == "tukey" else "hann"
        return get_window(spec, self.n_fft)  # periodic, as scipy.signal.spectrogram uses it

    @cached_property
    def _density_scale(self) -> np.ndarray:
        """Per-bin factor turning |rfft|^2 into one-sided PSD (scipy's 'density' scaling)."""
        scale = np.full(self.band.stop - self.band.start, 1.0 / (self.sample_rate * np.sum(self.window_values ** 2)))
        bins = np.arange(self.band.start, self.band.stop)
        last = self.n_fft // 2 if self.n_fft % 2 == 0 else None
        doubled = (bins != 0) & (bins != last)
        scale[doubled] *= 2.0
        return scale

    def complete_columns(self, n_samples: int) -> int:
        """Columns fully covered by the first `n_samples` samples of a stream."""
        return 0 if n_samples < self.n_fft else (n_samples - self.n_fft) // self.hop + 1


def settings_problems(values: dict) -> list[str]:
    """Every invalid spectrogram setting in `values`, each message naming field, value and what is allowed."""
    problems: list[str] = []
    fs = values.get("sample_rate")
    if not isinstance(fs, int | float) or not fs > 0:
        problems.append(f"sample_rate={fs!r} is invalid: it must be a positive number of samples per second")
        fs = None
    n_fft = values.get("n_fft")
    lo, hi = N_FFT_RANGE
    if not isinstance(n_fft, int) or not _is_power_of_two(n_fft) or not lo <= n_fft <= hi:
        problems.append(f"n_fft={n_fft!r} is invalid: it must be a power of two from {lo} to {hi} "
                        "(the paper uses 64 to 4096)")
    f_min, f_max = values.get("f_min", 0.0), values.get("f_max")
    if f_min is None or f_min < 0:
        problems.append(f"f_min={f_min!r} is invalid: it must be >= 0 Hz")
    if fs is not None:
        top = fs / 2.0 if f_max is None else f_max
        if f_max is not None and not 0 < f_max <= fs / 2.0:
            problems.append(f"f_max={f_max!r} is invalid: it must be in (0, {fs / 2.0:g}] Hz, the Nyquist "
                            f"frequency of sample_rate={fs:g}")
        elif f_min is not None and f_min >= top:
            problems.append(f"f_min={f_min!r} is invalid: it must be below f_max={top:g} Hz")
        elif f_min is not None and isinstance(n_fft, int) and n_fft > 0:
            bins = np.fft.rfftfreq(n_fft, 1.0 / fs)
            if not np.any((bins >= f_min) & (bins <= top)):
                problems.append(f"f_min={f_min!r}, f_max={top!r} contain no FFT bin at n_fft={n_fft} "
                                f"(bin spacing {fs / n_fft:g} Hz): widen the band or raise n_fft")
    db_min, db_max = values.get("db_min"), values.get("db_max")
    if not (isinstance(db_min, int | float) and isinstance(db_max, int | float)) or db_min >= db_max:
        problems.append(f"db_min={db_min!r}, db_max={db_max!r} are invalid: db_min must be below db_max "
                        "(dB re 1 unit^2/Hz)")
    window = values.get("window")
    if window not in WINDOWS:
        problems.append(f"window={window!r} is invalid: allowed {list(WINDOWS)}")
    alpha = values.get("tukey_alpha")
    if not isinstance(alpha, int | float) or not 0.0 <= alpha <= 1.0:
        problems.append(f"tukey_alpha={alpha!r} is invalid: it must be in [0, 1]")
    for name in ("width", "height"):
        v = values.get(name)
        if not isinstance(v, int) or isinstance(v, bool) or v <= 0:
            problems.append(f"{name}={v!r} is invalid: it must be a positive whole number of pixels")
    return problems


# ---- PSD columns -------------------------------------------------------------------------------
def psd_columns(segments: np.ndarray, settings: SpectrogramSettings) -> np.ndarray:
    """One-sided PSD of each row of `segments` (k, n_fft), band bins only: shape (k, bins).

    Rows containing NaN (missing samples) come out NaN, so the image draws them black.
    """
    x = segments - segments.mean(axis=-1, keepdims=True)  # detrend='constant'
    x *= settings.window_values
    spectrum = np.fft.rfft(x, axis=-1)[:, settings.band]
    squares = spectrum.view(np.float64)  # (re, im) pairs; squaring them in place is the fast |X|^2
    squares *= squares
    psd = squares[:, 0::2] + squares[:, 1::2]
    psd *= settings._density_scale
    return psd


def column_segments(samples: np.ndarray, settings: SpectrogramSettings, first: int, count: int) -> np.ndarray:
    """Columns first..first+count-1 (column k starts at sample k*hop) of `samples` (..., n): a view of
    shape (..., count, n_fft)."""
    hop, n = settings.hop, settings.n_fft
    windows = np.lib.stride_tricks.sliding_window_view(samples, n, axis=-1)[..., ::hop, :]
    return windows[..., first:first + count, :]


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
    from .image import ColumnImager

    s = SpectrogramSettings(sample_rate=sample_rate, **settings)
    _, psd = spectrogram_psd(samples, sample_rate, **settings)
    imager = ColumnImager(s)
    pixels = np.zeros((s.height, s.width), dtype=np.uint8)
    if psd.shape[1]:
        pixels[:, s.width - psd.shape[1]:] = imager.columns(psd.T)
    return imager.to_rgb(pixels)
