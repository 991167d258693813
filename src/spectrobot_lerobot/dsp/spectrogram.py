"""The one definition of the tactile spectrogram: settings, geometry, PSD columns (rendering: render.py).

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

from ..checks import is_finite_number, is_whole_number, number_problem
from ..limits import MAX_SAMPLE_RATE, MIN_SAMPLE_RATE

WINDOWS = ("tukey", "hann")
N_FFT_RANGE = (16, 65536)
MAX_SPAN_S = 600.0  # seconds behind one image
MAX_IMAGE = 4096  # pixels a side
MAX_HISTORY = 1 << 24  # samples behind one image (the camera buffers twice that: 256 MiB of float64)
MAX_DB = 400.0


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
        from scipy.signal import get_window  # here: importing scipy.signal costs ~1 CPU-s in every LeRobot process

        spec = ("tukey", self.tukey_alpha) if self.window == "tukey" else "hann"
        return get_window(spec, self.n_fft)  # periodic, as scipy.signal.spectrogram uses it

    @cached_property
    def density_scale(self) -> np.ndarray:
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
    """Every invalid spectrogram setting in `values`.

    Parameters
    ----------
    values : dict
        SpectrogramSettings field names to values (sample_rate S/s, f_min/f_max Hz, db_min/db_max dB, ...).

    Returns
    -------
    problems : list of str
        One message per invalid field, naming the field, the value and what is allowed (empty: valid).
        Every number must be finite and bounded (MAX_IMAGE pixels a side, MAX_HISTORY samples per image).
    """
    problems: list[str] = []
    fs = values.get("sample_rate")
    if problem := number_problem("sample_rate", fs, MIN_SAMPLE_RATE, MAX_SAMPLE_RATE, unit="S/s"):
        problems.append(problem)
        fs = None
    n_fft = values.get("n_fft")
    lo, hi = N_FFT_RANGE
    if not is_whole_number(n_fft) or not _is_power_of_two(n_fft) or not lo <= n_fft <= hi:
        problems.append(f"n_fft={n_fft!r} is invalid: it must be a power of two from {lo} to {hi} "
                        "(the paper uses 64 to 4096)")
        n_fft = None
    f_min, f_max = values.get("f_min", 0.0), values.get("f_max")
    if problem := number_problem("f_min", f_min, 0.0, unit="Hz"):
        problems.append(problem)
        f_min = None
    if f_max is not None and not is_finite_number(f_max):
        problems.append(f"f_max={f_max!r} is invalid: it must be a finite number of Hz (or null: Nyquist)")
    elif fs is not None:
        top = fs / 2.0 if f_max is None else f_max
        if f_max is not None and not 0 < f_max <= fs / 2.0:
            problems.append(f"f_max={f_max!r} is invalid: it must be in (0, {fs / 2.0:g}] Hz, the Nyquist "
                            f"frequency of sample_rate={fs:g}")
        elif f_min is not None and f_min >= top:
            problems.append(f"f_min={f_min!r} is invalid: it must be below f_max={top:g} Hz")
        elif f_min is not None and n_fft is not None:
            bins = np.fft.rfftfreq(n_fft, 1.0 / fs)
            if not np.any((bins >= f_min) & (bins <= top)):
                problems.append(f"f_min={f_min!r}, f_max={top!r} contain no FFT bin at n_fft={n_fft} "
                                f"(bin spacing {fs / n_fft:g} Hz): widen the band or raise n_fft")
    db_min, db_max = values.get("db_min"), values.get("db_max")
    bad_db = [f"{name}={v!r}" for name, v in (("db_min", db_min), ("db_max", db_max))
              if not is_finite_number(v) or abs(v) > MAX_DB]
    if bad_db:
        problems.append(f"{', '.join(bad_db)} {'is' if len(bad_db) == 1 else 'are'} invalid: the dB window's "
                        f"ends must be finite numbers within +-{MAX_DB:g} dB (re 1 unit^2/Hz)")
    elif db_min >= db_max:
        problems.append(f"db_min={db_min!r}, db_max={db_max!r} are invalid: db_min must be below db_max "
                        "(dB re 1 unit^2/Hz)")
    window = values.get("window")
    if window not in WINDOWS:
        problems.append(f"window={window!r} is invalid: allowed {list(WINDOWS)}")
    alpha = values.get("tukey_alpha")
    if problem := number_problem("tukey_alpha", alpha, 0.0, 1.0):
        problems.append(problem)
    size_ok = True
    for name in ("width", "height"):
        v = values.get(name)
        if problem := number_problem(name, v, 1, MAX_IMAGE, integer=True, unit="pixels"):
            problems.append(problem)
            size_ok = False
    if size_ok and n_fft is not None:
        history = n_fft + (values["width"] - 1) * (n_fft // 2)
        if history > MAX_HISTORY:
            problems.append(f"n_fft={n_fft}, width={values['width']} are invalid together: one image would span "
                            f"{history} samples, more than {MAX_HISTORY} (the camera buffers two images' worth)")
        elif fs is not None and history / fs > MAX_SPAN_S:
            problems.append(f"n_fft={n_fft}, width={values['width']} are invalid at sample_rate={fs:g}: one image "
                            f"would span {history / fs:.0f} s, more than {MAX_SPAN_S:g} s")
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
    psd *= settings.density_scale
    return psd


def column_segments(samples: np.ndarray, settings: SpectrogramSettings, first: int, count: int) -> np.ndarray:
    """Columns first..first+count-1 (column k starts at sample k*hop) of `samples` (..., n): a view of
    shape (..., count, n_fft)."""
    hop, n = settings.hop, settings.n_fft
    windows = np.lib.stride_tricks.sliding_window_view(samples, n, axis=-1)[..., ::hop, :]
    return windows[..., first:first + count, :]
