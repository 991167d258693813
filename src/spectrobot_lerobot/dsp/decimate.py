"""Streaming anti-aliased decimation: a 200 kS/s device giving the paper's 20 kS/s reference condition.

A linear-phase FIR low-pass (scipy's Kaiser-window design) and keeping every N-th output: output sample m
is sum_j h[j] x[m N - j], i.e. it lands on input index m N, on a grid anchored at input index 0 of the
stream, so a live stream and an offline array of the same samples give the same outputs. The sum runs tap
by tap with elementwise numpy (never BLAS, whose blocking depends on the batch), so every output is the
same bytes however the input was split into blocks: the camera's frame with decimation equals the offline
render of the same samples byte for byte. A gap in the input is never bridged: the outputs whose window
would span missing samples are not made (a gap in the output, which the image draws black).

The filter passes 0 to `passband` x the new Nyquist frequency and attenuates by at least `STOPBAND_DB`
from the new Nyquist frequency up, so nothing above it aliases into the picture by more than that; the top
(1 - passband) of the new band is the transition (measured: benchmarks/bench_decimate.py).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

STOPBAND_DB = 80.0
PASSBAND = 0.9  # of the new Nyquist frequency: the band shown undistorted
MAX_FACTOR = 64


def kaiser_lowpass(cutoff: float, width: float, fs: float = 2.0, stopband_db: float = STOPBAND_DB) -> np.ndarray:
    """A linear-phase Kaiser-window low-pass (scipy's `kaiserord` + `firwin`): the one FIR design of the
    package, shared by the decimation here and the listening chain's resampler (sonify.py).

    Parameters
    ----------
    cutoff : float
        The -6 dB point, in the unit of `fs` (Hz, or cycles per sample x 2 with the default fs=2).
    width : float
        Transition band width, same unit.
    fs : float
        Sample rate; 2.0 makes `cutoff` and `width` fractions of the Nyquist frequency.
    stopband_db : float
        Attenuation from `cutoff + width / 2` up, dB.

    Returns
    -------
    taps : ndarray, shape (numtaps,)
        An odd number of taps (a whole-sample delay), DC gain 1 before any normalisation.
    """
    from scipy.signal import firwin, kaiserord  # here: scipy.signal costs ~1 CPU-s to import (spectrogram.py)

    numtaps, beta = kaiserord(stopband_db, width / (fs / 2))
    return firwin(numtaps | 1, cutoff, window=("kaiser", beta), fs=fs)


@lru_cache(maxsize=16)
def lowpass(factor: int) -> np.ndarray:
    """The decimation filter's taps for `factor` (odd count, unit DC gain)."""
    nyquist_out = 0.5 / factor  # in cycles per input sample
    width = (1.0 - PASSBAND) * nyquist_out * 2  # transition width, normalised to the input Nyquist (=1)
    cutoff = (PASSBAND + 1.0) / 2 * nyquist_out * 2  # the middle of the transition band
    h = kaiser_lowpass(cutoff, width)
    return h / h.sum()


class Decimator:
    """Decimate one or more channels by `factor`, block by block, with the filter state kept."""

    def __init__(self, factor: int, channels: int = 1) -> None:
        if not isinstance(factor, int) or not 1 <= factor <= MAX_FACTOR:
            raise ValueError(f"factor={factor!r} is invalid: allowed 1..{MAX_FACTOR}")
        self.factor = factor
        self.channels = channels
        self.taps = lowpass(factor) if factor > 1 else np.ones(1)
        self.lost_input = 0  # input samples missing from the stream (gaps), as the device lost them
        self._tail = np.empty((0, channels))
        self._tail_start: int | None = None  # input index of _tail[0]

    @property
    def delay(self) -> int:
        """Input samples between an output's index and its window's newest sample (the filter's span)."""
        return len(self.taps) - 1

    def push(self, samples: np.ndarray, first_index: int) -> tuple[np.ndarray, int | None]:
        """Add input samples (n,) or (n, channels) starting at input index `first_index`. Returns the new
        outputs (k,) or (k, channels) and the output index of the first one (None when none)."""
        x = np.asarray(samples, dtype=np.float64)
        one = x.ndim == 1
        x = x[:, None] if one else x
        if self.factor == 1:
            return (x[:, 0] if one else x), first_index
        if self._tail_start is not None and first_index != self._tail_start + len(self._tail):
            if first_index < self._tail_start + len(self._tail):
                raise ValueError(f"samples overlap: first_index={first_index}, expected "
                                 f"{self._tail_start + len(self._tail)}")
            self.lost_input += first_index - (self._tail_start + len(self._tail))
            self._tail = np.empty((0, self.channels))  # a gap: never filter across it
        if not len(self._tail):
            self._tail_start = first_index
        self._tail = np.concatenate((self._tail, x)) if len(self._tail) else x.copy()
        span = len(self.taps)
        start = self._tail_start
        first_out = -(-(start + span - 1) // self.factor)  # the first output whose whole window is here
        last_out = (start + len(self._tail) - 1) // self.factor
        count = last_out - first_out + 1
        if count <= 0:
            return np.empty((0,) if one else (0, self.channels)), None
        out = np.zeros((count, self.channels))
        # output m uses inputs m*N - span + 1 .. m*N; in the tail: offsets (m*N - start) - span + 1 ..
        base = first_out * self.factor - start - span + 1
        stride = self.factor
        for j, h in enumerate(self.taps[::-1]):  # tap order fixed: the same sum for every output
            out += h * self._tail[base + j: base + j + (count - 1) * stride + 1: stride]
        keep = (last_out + 1) * self.factor - span + 1 - start  # what the next output needs
        if keep > 0:
            self._tail = self._tail[keep:]
            self._tail_start = start + keep
        return (out[:, 0] if one else out), first_out


def decimate(samples: np.ndarray, factor: int, first_index: int = 0) -> tuple[np.ndarray, int | None]:
    """Offline: the outputs the streaming decimator makes from this whole array.

    Parameters
    ----------
    samples : ndarray, shape (n,) or (n, channels)
        Oldest first, at the input rate.
    factor : int
        1..MAX_FACTOR; the output rate is the input rate / factor.
    first_index : int
        Input stream index of samples[0].

    Returns
    -------
    out : ndarray, shape (m,) or (m, channels)
        The low-passed samples at the output rate (the filter's delay compensated).
    first_out : int or None
        Output stream index of out[0] (None: no output yet).
    """
    return Decimator(factor, 1 if np.ndim(samples) == 1 else np.shape(samples)[1]).push(samples, first_index)
