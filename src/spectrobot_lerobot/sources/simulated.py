"""A deterministic synthetic vibration sensor, paced in real time (or as fast as it is consumed).

The signal of each channel is a pure function of (seed, channel, sample index), so it does not depend on
block sizes or timing: a sensor noise floor, motor/structural harmonics with a slow wobble, and impact
transients that ring the gripper's resonances. Levels are in g and sit inside the default dB window
(-110 to -40 dB re 1 g^2/Hz): floor -101 dB (median, n_FFT 512 at 20 kS/s), impacts up to about -57 dB.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Hashable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..checks import bool_problem, number_problem
from ..errors import SourceConfigError
from .base import DEFAULT_SAMPLE_RATE, ChannelInfo, SampleBlock, Source, SourceConfig, SourceSpec, channel_index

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


def _chunk_seed(seed: int, channel: int, chunk: int, *extra: int) -> list[int]:
    """Seed entropy for one chunk (or second) of the stream; negative ones (the time before a source
    was opened, for a full first image) get their own entropy, as numpy seeds must be >= 0."""
    return [seed, channel, chunk, *extra] if chunk >= 0 else [seed, channel, -chunk, *extra, 1]


@functools.lru_cache(maxsize=64)
def _noise_chunk(seed: int, channel: int, chunk: int) -> np.ndarray:
    """One chunk of unit white noise, read-only. Cached: a stream read in small blocks (a 5 ms poll) touches
    each chunk many times, and seeding a generator costs more than the block's other samples."""
    x = np.random.default_rng(_chunk_seed(seed, channel, chunk)).standard_normal(CHUNK)
    x.flags.writeable = False
    return x


def noise_floor(seed: int, channel: int, start: int, n: int, sample_rate: float,
                density: float = NOISE_DENSITY) -> np.ndarray:
    """White noise of the given one-sided PSD (unit^2/Hz), drawn chunk by chunk so it is index-exact."""
    std = np.sqrt(density * sample_rate / 2.0)
    first, last = start // CHUNK, (start + n - 1) // CHUNK
    off = start - first * CHUNK
    if first == last:  # a block inside one chunk, as most streamed blocks are: no copy of the chunk
        return std * _noise_chunk(seed, channel, first)[off:off + n]
    parts = [_noise_chunk(seed, channel, c) for c in range(first, last + 1)]
    whole = np.concatenate(parts) if parts else np.empty(0)
    return std * whole[off:off + n]


def channel_number(channel: str | int, label: str = "source.channel") -> int:
    """0..7, or 'ch0'..'ch7'."""
    if (index := channel_index(channel, N_CHANNELS, ("ch",))) is not None:
        return index
    raise SourceConfigError(f"{label}={channel!r} is invalid for source type 'simulated': allowed "
                            f"0..{N_CHANNELS - 1} or 'ch0'..'ch{N_CHANNELS - 1}'")


@SourceConfig.register_subclass("simulated")
@dataclass(kw_only=True)
class SimulatedSourceConfig(SourceConfig):
    """`source: {type: simulated}`: a deterministic eight-channel vibration sensor (the default)."""

    seed: int = 0  # the signal's seed: each seed is another sensor
    paced: bool = True  # true: real time; false: as fast as the camera takes samples (tests, benchmarks)

    backend = "spectrobot_lerobot.sources.simulated:SimulatedSource"
    channel_parser = staticmethod(channel_number)
    max_rate = MAX_RATE

    def problems(self) -> list[str]:
        problems = super().problems()
        for msg in (number_problem("source.seed", self.seed, 0, integer=True),
                    bool_problem("source.paced", self.paced)):
            if msg is not None:
                problems.append(msg)
        return problems

    def spec(self) -> SourceSpec:
        return SourceSpec("simulated", f"seed={self.seed}", {"sample_rate": float(self.sample_rate),
                                                            "paced": self.paced})


class SimulatedSignal:
    """The synthetic sensor: `generate(start, n)` gives samples start..start+n-1 of one channel."""

    def __init__(self, seed: int = 0, sample_rate: float = DEFAULT_SAMPLE_RATE) -> None:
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
            rng = np.random.default_rng(_chunk_seed(self.seed, channel, second, 7))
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

    type = "simulated"
    poll_interval_s = 0.005
    block = 2048  # unpaced block size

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
        n = channel_number(channel)
        return ChannelInfo(key=n, name=f"ch{n}", sample_rate=self.sample_rate, unit="g")

    def _remove_channel(self, key: Hashable) -> None:
        pass

    def _history_blocks(self, key: Hashable, samples: int) -> list[SampleBlock]:
        """The signal is a function of the index: the `samples` before now are generated (the sensor
        "was running" before connect; before the source opened, at negative indices)."""
        start = self.produced - samples
        return [SampleBlock(self.signal.generate(key, start, samples), start, start / self.sample_rate,
                            self.sample_rate)]

    def _poll(self) -> None:
        with self._lock:  # held while publishing: a new subscriber's history ends where the stream goes on
            published = self._produce()
        if self.paced or not published:
            self._stop.wait(self.poll_interval_s)

    def _produce(self) -> bool:
        """Publish what is due (paced: what the wall clock says; unpaced: a block when every subscriber
        has room). Returns whether anything was published."""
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
            return False
        for key in keys:
            self._publish(key, self.signal.generate(key, self.produced, n), self.produced,
                          self.produced / self.sample_rate, self.sample_rate)
        self.produced += n
        return True

    @classmethod
    def find(cls) -> list[dict[str, Any]]:
        return [{"id": f"simulated:ch{c}", "name": f"simulated ch{c}", "simulator": True,
                 "settings": {"type": "simulated", "channel": c}} for c in range(N_CHANNELS)]
