"""The listening chain, pure numerics: a tactile stream in, audio at the output's rate out, all state kept.

A band-pass, an optional frequency shift (heterodyne, as a bat detector does) or frequency division that
brings an ultrasonic band down into hearing, resampling to the output's rate, and a gain. Every filter
streams with kept state, so the output of any block split equals that of the whole stream (block
boundaries are inaudible). The resampler's low-pass is the package's one Kaiser design (decimate.py).
Playing it to a device is listen.py's job.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np

from .decimate import kaiser_lowpass

MAX_GAIN_DB = 80.0
MAX_DIVIDE = 16
BANDPASS_ORDER = 4  # per edge (Butterworth): 24 dB/octave
ANTIALIAS_ORDER = 8  # elliptic, 0.1 dB ripple, STOPBAND_DB down: the decimation's low-pass
STOPBAND_DB = 80.0  # anti-alias and image rejection
MAX_RATIO_TERMS = 1000  # output_rate / sample_rate as a fraction up/down with terms below this
AUDIBLE_FRACTION = 0.45  # of the output rate: the resampler's passband ends here


class StreamingResampler:
    """Rational resampling by up/down with a polyphase FIR, block by block: the output of any split equals
    `scipy.signal.upfirdn(taps, x, up, down)` of the whole stream."""

    def __init__(self, up: int, down: int, taps: np.ndarray) -> None:
        self.up, self.down = int(up), int(down)
        self.taps = np.asarray(taps, dtype=np.float64)
        k = -(-len(self.taps) // self.up)
        padded = np.zeros(k * self.up)
        padded[:len(self.taps)] = self.taps
        self._poly = padded.reshape(k, self.up).T[:, ::-1].copy()  # [phase, oldest..newest input]
        self._k = k
        self.reset()

    def reset(self) -> None:
        self._buf = np.zeros(self._k - 1)  # inputs before the stream are zero
        self._buf_start = -(self._k - 1)  # input index of _buf[0]
        self._n_in = 0
        self._n_out = 0

    def process(self, x: np.ndarray, chunk: int = 2048) -> np.ndarray:
        """Resample the next input block.

        Parameters
        ----------
        x : ndarray, shape (n,)
            The next input samples, at the input rate.
        chunk : int
            Outputs computed per vectorised step (memory only; the result does not depend on it).

        Returns
        -------
        y : ndarray, shape (m,)
            Every output whose newest input has now arrived, at input rate x up / down.
        """
        self._buf = np.concatenate([self._buf, np.asarray(x, dtype=np.float64)])
        self._n_in += len(x)
        # outputs whose newest input (index n*down // up) has arrived
        n_end = (self._n_in * self.up - 1) // self.down + 1 if self._n_in else 0
        outs = []
        window = np.arange(self._k)
        for n0 in range(self._n_out, n_end, chunk):
            n = np.arange(n0, min(n0 + chunk, n_end))
            t = n * self.down
            newest, phase = t // self.up, t % self.up
            idx = (newest - self._buf_start - (self._k - 1))[:, None] + window[None, :]
            outs.append(np.einsum("ij,ij->i", self._poly[phase], self._buf[idx]))
        self._n_out = max(self._n_out, n_end)
        keep_from = (self._n_out * self.down) // self.up - (self._k - 1)  # oldest input the next output needs
        drop = max(0, keep_from - self._buf_start)
        self._buf, self._buf_start = self._buf[drop:], self._buf_start + drop
        return np.concatenate(outs) if outs else np.empty(0)


def resampler_for(rate_in: float, rate_out: float, cutoff_hz: float) -> StreamingResampler:
    """A resampler from `rate_in` to `rate_out` through a Kaiser-window low-pass at `cutoff_hz`, transition up
    to the lower Nyquist frequency (at least 10 % of the cutoff), stop band `STOPBAND_DB` down.

    Parameters
    ----------
    rate_in, rate_out : float
        Input and output sample rates, S/s; their ratio is approximated by a fraction with terms below
        `MAX_RATIO_TERMS`.
    cutoff_hz : float
        Top of the band to keep, Hz (capped at `AUDIBLE_FRACTION` of the lower rate).

    Returns
    -------
    StreamingResampler
        With `up`, `down` and `taps` (gain `up`, so the output keeps the input's level).
    """
    ratio = Fraction(rate_out / rate_in).limit_denominator(MAX_RATIO_TERMS)
    up, down = ratio.numerator, ratio.denominator
    fs_up = rate_in * up
    nyquist = min(rate_in, rate_out) / 2.0
    cutoff = min(cutoff_hz, AUDIBLE_FRACTION * 2 * nyquist)
    width = max(nyquist - cutoff, 0.1 * cutoff)  # transition band, Hz
    taps = kaiser_lowpass(min(cutoff + width / 2, 0.999 * fs_up / 2), width, fs=fs_up, stopband_db=STOPBAND_DB) * up
    return StreamingResampler(up, down, taps)


class FrequencyDivider:
    """Every frequency divided by `factor`, in real time (a bat detector's frequency division, done with a
    phase vocoder instead of zero crossings, so levels and spectra survive): the stream is compressed in
    time by `factor` (analysis hop = factor x synthesis hop, each bin's phase advanced at its measured
    frequency) and the result is read at rate / factor, which restores the duration. A 20-100 kHz band at
    200 kS/s divided by 5 plays as 4-20 kHz. Input at `rate`; output at `rate / factor`, `FRAME` samples late."""

    FRAME = 4096  # analysis window (Hann): 20 ms at 200 kS/s, 49 Hz bins

    def __init__(self, factor: int) -> None:
        self.factor = int(factor)
        # the analysis hop at most FRAME/4: a Hann main lobe's bins (+-2) then measure one tone's frequency
        # without phase wrapping; the synthesis hop is factor times shorter (overlap >= 4 x factor)
        self.hop_out = max(1, self.FRAME // (4 * self.factor))
        self.hop_in = self.factor * self.hop_out
        self._window = np.hanning(self.FRAME + 1)[:-1]  # periodic Hann
        self._norm = np.sum(self._window ** 2) / self.hop_out  # the overlap-added Hann^2 (ripple < 1e-6)
        self._omega = 2 * np.pi * np.arange(self.FRAME // 2 + 1) / self.FRAME  # bin centres, rad/sample
        self.reset()

    def reset(self) -> None:
        self._in = np.empty(0)
        self._prev_phase: np.ndarray | None = None
        self._phase = np.zeros(self.FRAME // 2 + 1)
        self._ola = np.zeros(self.FRAME)

    def process(self, x: np.ndarray) -> np.ndarray:
        """Divide the next input block.

        Parameters
        ----------
        x : ndarray, shape (n,)
            Input samples, at the input rate.

        Returns
        -------
        y : ndarray, shape (m,)
            Whole synthesis hops (m a multiple of `hop_out`, possibly 0), at the input rate / factor.
        """
        self._in = np.concatenate([self._in, np.asarray(x, dtype=np.float64)])
        outs = []
        while len(self._in) >= self.FRAME:
            spectrum = np.fft.rfft(self._window * self._in[:self.FRAME])
            magnitude, phase = np.abs(spectrum), np.angle(spectrum)
            if self._prev_phase is None:
                self._phase = phase.copy()
            else:  # each bin's true frequency from its phase advance over one analysis hop
                deviation = phase - self._prev_phase - self._omega * self.hop_in
                deviation -= 2 * np.pi * np.round(deviation / (2 * np.pi))
                self._phase += (self._omega + deviation / self.hop_in) * self.hop_out
            self._prev_phase = phase
            frame = np.fft.irfft(magnitude * np.exp(1j * self._phase), self.FRAME) * self._window / self._norm
            self._ola += frame
            outs.append(self._ola[:self.hop_out].copy())
            self._ola = np.concatenate([self._ola[self.hop_out:], np.zeros(self.hop_out)])
            self._in = self._in[self.hop_in:]
        return np.concatenate(outs) if outs else np.empty(0)


class Sonifier:
    """Band-pass, shift down, decimate, resample, gain: one tactile block in, its audio out, all state kept.

    At a high source rate most of the work is the rate change, so it is split: an elliptic IIR low-pass at
    the top of the (shifted) band, then keeping every `decimation`-th sample, brings the rate down by an
    integer factor to the lowest rate at or above the output's; a polyphase FIR with a wide transition then
    does what is left of the ratio (nothing, for 192 kS/s to 48 kS/s). The low-pass also removes the mixing
    image above the shifted band.
    """

    def __init__(self, rate_in: float, rate_out: float, band: tuple[float, float], shift_hz: float = 0.0,
                 gain_db: float = 0.0, divide: int = 1) -> None:
        from scipy import signal  # here: importing scipy.signal costs ~1 CPU-s (dsp/spectrogram.py)

        self.rate_in, self.rate_out = float(rate_in), float(rate_out)
        low, high = band
        self.shift = float(shift_hz)
        self.gain = 10.0 ** (gain_db / 20.0)
        nyquist = self.rate_in / 2.0
        self._divider = FrequencyDivider(divide) if divide > 1 else None
        if low > 0 and high < nyquist:
            self._band = signal.butter(BANDPASS_ORDER, [low, high], "bandpass", fs=self.rate_in, output="sos")
        elif low > 0:
            self._band = signal.butter(BANDPASS_ORDER, low, "highpass", fs=self.rate_in, output="sos")
        elif high < nyquist:
            self._band = signal.butter(BANDPASS_ORDER, high, "lowpass", fs=self.rate_in, output="sos")
        else:
            self._band = None  # the whole band: nothing to cut
        # after a divider the chain runs at rate_in / divide, on the divided band
        rate = self.rate_in / divide
        top = min((high - self.shift) / divide, AUDIBLE_FRACTION * self.rate_out)
        self.decimation = max(1, int(rate // self.rate_out))
        self._antialias = None
        if self.decimation > 1 or self.shift:
            edge = min(top, 0.9 * (rate / 2.0) / self.decimation)
            self._antialias = signal.ellip(ANTIALIAS_ORDER, 0.1, STOPBAND_DB, edge, fs=rate, output="sos")
        self._resampler = resampler_for(rate / self.decimation, self.rate_out, top)
        self._sosfilt = signal.sosfilt
        self.clipped = 0
        self.nonfinite = 0  # NaN/inf input samples, played as silence
        self.reset()

    def reset(self) -> None:
        self._zi = {name: None if sos is None else np.zeros((sos.shape[0], 2))
                    for name, sos in (("band", self._band), ("antialias", self._antialias))}
        self._resampler.reset()
        if self._divider is not None:
            self._divider.reset()
        self._n = 0  # input samples since the last reset: the mixer's phase
        self._skip = 0  # samples to skip before the next one the decimation keeps

    def _filter(self, name: str, sos: np.ndarray | None, x: np.ndarray) -> np.ndarray:
        if sos is None:
            return x
        y, self._zi[name] = self._sosfilt(sos, x, zi=self._zi[name])
        return y

    def process(self, x: np.ndarray) -> np.ndarray:
        """Sonify the next tactile block.

        Parameters
        ----------
        x : ndarray, shape (n,)
            Samples at `rate_in`, in the source's unit (1.0 plays as full scale before the gain). NaN and
            inf play as silence (counted in `nonfinite`).

        Returns
        -------
        y : ndarray, shape (m,)
            Audio at `rate_out`, clipped to [-1, 1] (clipped samples counted in `clipped`).
        """
        x = np.asarray(x, dtype=np.float64)
        bad = ~np.isfinite(x)
        if bad.any():  # one NaN would poison every filter's state for good: play it as silence, counted
            self.nonfinite += int(bad.sum())
            x = np.where(bad, 0.0, x)
        x = self._filter("band", self._band, x)
        if self.shift:
            cycles = np.mod((self._n + np.arange(len(x))) * (self.shift / self.rate_in), 1.0)
            x = 2.0 * x * np.cos(2 * np.pi * cycles)  # x2: the lower sideband keeps the band's level
        self._n += len(x)
        if self._divider is not None:
            x = self._divider.process(x)
            if not len(x):  # the divider emits whole synthesis hops only
                return np.empty(0)
        x = self._filter("antialias", self._antialias, x)
        if self.decimation > 1:
            kept = x[self._skip::self.decimation]
            self._skip = (self._skip - len(x)) % self.decimation
            x = kept
        y = (x if self._resampler.up == self._resampler.down else self._resampler.process(x)) * self.gain
        over = np.abs(y) > 1.0
        if over.any():
            self.clipped += int(over.sum())
            np.clip(y, -1.0, 1.0, out=y)
        return y
