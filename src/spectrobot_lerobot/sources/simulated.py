"""A deterministic synthetic vibration sensor, paced in real time (or as fast as it is consumed).

The signal of each channel is a pure function of (seed, channel, sample index), so it does not depend on
block sizes or timing: a sensor noise floor, motor/structural harmonics with a slow wobble, and impact
transients that ring the gripper's resonances. Levels are in g and sit inside the default dB window
(-110 to -40 dB re 1 g^2/Hz): floor -101 dB (median, n_FFT 512 at 20 kS/s), impacts up to about -57 dB.
"""

from __future__ import annotations

import time
from collections.abc import Hashable, Mapping
from typing import Any

import numpy as np

from ..errors import SourceConfigError
from .base import ChannelInfo, Source, SourceSpec

N_CHANNELS = 8
MAX_RATE = 200_000.0
CHUNK = 4096  # noise is drawn per chunk from its own seed: any block split gives the same samples
NOISE_DENSITY = 1e-10  # g^2/Hz, white: -100 dB
RESONANCES_HZ = (1_850.0, 4_300.0, 7_600.0, 23_000.0, 61_000.0)  # the gripper's modes; above Nyquist dropped
IMPACT_RATE_HZ = 2.5  # mean impacts per second
RING_SECONDS = 0.06  # an impact's ring-down is computed over this span


def ringdown(t: np.ndarray, amplitude: float, freqs: np.ndarray, gains: np.ndarray, decays: np.ndarray,
             phases: np.ndarray) -> np.ndarray:
    """Sum of exponentially decaying sines for t >= 0 (seconds after the impact); zero before."""
    t = np.asarray(t, dtype=np.float64)
    alive = t >= 0
    out = np.zeros_like(t)
    tt = t[alive][:, None]
    out[alive] = amplitude * np.sum(gains * np.exp(-tt / decays) * np.sin(2 * np.pi * freqs * tt + phases), axis=1)
    return out


def noise_floor(seed: int, channel: int, start: int, n: int, sample_rate: float,
                density: float = NOISE_DENSITY) -> np.ndarray:
    """White noise of the given one-sided PSD (unit^2/Hz), drawn chunk by chunk so it is index-exact."""
    std = np.sqrt(density * sample_rate / 2.0)
    first, last = start // CHUNK, (start + n - 1) // CHUNK
    parts = [np.random.default_rng([seed, channel, c]).standard_normal(CHUNK) for c in range(first, last + 1)]
    whole = np.concatenate(parts) if parts else np.empty(0)
    off = start - first * CHUNK
    return std * whole[off:off + n]


class SimulatedSignal:
    """The synthetic sensor: `generate(start, n)` gives samples start..start+n-1 of one channel."""

    def __init__(self, seed: int = 0, sample_rate: float = 20_000.0) -> None:
        self.seed = int(seed)
        self.sample_rate = float(sample_rate)
        rng = np.random.default_rng([self.seed, 999])
        self._motor_hz = rng.uniform(90.0, 140.0, N_CHANNELS)
        self._wobble = rng.uniform(0.0, 2 * np.pi, N_CHANNELS)
        nyq = self.sample_rate / 2.0
        self._modes = np.array([f for f in RESONANCES_HZ if f < 0.9 * nyq])

    def generate(self, channel: int, start: int, n: int) -> np.ndarray:
        fs = self.sample_rate
        idx = np.arange(start, start + n, dtype=np.float64)
        t = idx / fs
        x = noise_floor(self.seed, channel, start, n, fs)
        # motor harmonics whose pitch wobbles slowly (+-3 %) like a joint speeding up and slowing down
        f0 = self._motor_hz[channel]
        phase = 2 * np.pi * f0 * (t - 0.03 / (2 * np.pi * 0.4) * np.cos(2 * np.pi * 0.4 * t + self._wobble[channel]))
        for k, amp in ((1, 2e-3), (2, 1e-3), (3, 6e-4), (5, 3e-4), (8, 2e-4)):
            if k * f0 < fs / 2:
                x += amp * np.sin(k * phase)
        x += self._impacts(channel, t)
        return x

    def _impacts(self, channel: int, t: np.ndarray) -> np.ndarray:
        """Impacts of the whole seconds overlapping t (and the one before, whose rings reach in)."""
        out = np.zeros_like(t)
        if not len(t) or not len(self._modes):
            return out
        for second in range(int(np.floor(t[0] - RING_SECONDS)), int(np.floor(t[-1])) + 1):
            if second < 0:
                continue
            rng = np.random.default_rng([self.seed, channel, second, 7])
            count = rng.poisson(IMPACT_RATE_HZ)
            for _ in range(count):
                t0 = second + rng.uniform(0.0, 1.0)
                amp = 0.02 * rng.lognormal(0.0, 0.6)
                gains = rng.uniform(0.3, 1.0, len(self._modes))
                decays = rng.uniform(0.004, 0.015, len(self._modes))
                phases = rng.uniform(0, 2 * np.pi, len(self._modes))
                lo, hi = np.searchsorted(t, [t0, t0 + RING_SECONDS])
                if hi > lo:
                    out[lo:hi] += ringdown(t[lo:hi] - t0, amp, self._modes, gains, decays, phases)
        return out


class SimulatedSource(Source):
    """Eight synthetic channels, generated on the reader thread at the wall-clock rate (paced) or as
    fast as every subscriber has room for (unpaced: nothing is ever dropped)."""

    kind = "simulated"
    poll_interval_s = 0.005
    block = 2048  # unpaced block size

    @classmethod
    def settings_problems(cls, settings: Mapping[str, Any]) -> list[str]:
        problems = []
        fs = settings.get("sample_rate", 0)
        if not 0 < fs <= MAX_RATE:
            problems.append(f"sample_rate={fs!r} is invalid for source='simulated': allowed up to {MAX_RATE:g} S/s")
        try:
            cls._channel_number(settings.get("channel", 0))
        except SourceConfigError as exc:
            problems.append(str(exc))
        return problems

    @classmethod
    def spec_for(cls, settings: Mapping[str, Any]) -> tuple[SourceSpec, str | int, dict[str, Any]]:
        options = {"sample_rate": float(settings.get("sample_rate", 20_000.0)),
                   "paced": bool(settings.get("paced", True))}
        return SourceSpec("simulated", f"seed={int(settings.get('seed', 0))}", options), settings.get("channel", 0), {}

    @staticmethod
    def _channel_number(channel: str | int) -> int:
        text = str(channel).removeprefix("ch")
        if text.isdigit() and 0 <= int(text) < N_CHANNELS:
            return int(text)
        raise SourceConfigError(f"channel={channel!r} is invalid for source='simulated': "
                                f"allowed 0..{N_CHANNELS - 1} or 'ch0'..'ch{N_CHANNELS - 1}'")

    def _connect(self) -> None:
        seed = int(self.spec.address.removeprefix("seed="))
        self.sample_rate = float(self.spec.options["sample_rate"])
        self.paced = bool(self.spec.options.get("paced", True))
        self.signal = SimulatedSignal(seed, self.sample_rate)
        self.produced = 0
        self._t0: float | None = None

    def _disconnect(self) -> None:
        pass

    def _add_channel(self, channel: str | int, options: Mapping[str, Any]) -> ChannelInfo:
        n = self._channel_number(channel)
        return ChannelInfo(key=n, name=f"ch{n}", sample_rate=self.sample_rate, unit="g")

    def _remove_channel(self, key: Hashable) -> None:
        pass

    def _poll(self) -> None:
        with self._lock:
            keys = list(self._subs)
        if self.paced:
            now = time.monotonic()
            if self._t0 is None:
                self._t0 = now
            n = int((now - self._t0) * self.sample_rate) - self.produced
        else:
            room = min((self._min_space(k) for k in keys), default=0)
            n = self.block if room >= self.block else 0
        if n <= 0 or not keys:
            if not keys and self.paced:
                self.produced += max(n, 0)  # the device keeps sampling while nobody listens
            self._stop.wait(self.poll_interval_s)
            return
        for key in keys:
            self._publish(key, self.signal.generate(key, self.produced, n), self.produced,
                          self.produced / self.sample_rate, self.sample_rate)
        self.produced += n
        if self.paced:
            self._stop.wait(self.poll_interval_s)

    @classmethod
    def find(cls) -> list[dict[str, Any]]:
        return [{"type": "spectrobot", "source": "simulated", "id": f"simulated:ch{c}", "name": f"simulated ch{c}",
                 "config": {"type": "spectrobot", "source": "simulated", "channel": c}} for c in range(N_CHANNELS)]
