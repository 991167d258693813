"""spectrobot-listen: hear the tactile sensor while you teleoperate.

The paper let its operators listen to the vibration. This plays a camera's source live to an audio output:
a band-pass, an optional frequency shift (heterodyne, as a bat detector does) that brings an ultrasonic band
down into hearing, resampling to the output's rate, and a gain. It takes the same camera settings as the
recording (`--camera.source.type=soundcard --camera.source.device=...`) and subscribes to the camera's
shared source connection (`acquire_source` with the camera's source spec): inside a process that already
streams that camera (a recording script that starts a `Listener`), it adds no second device connection;
run on its own, it opens the device like a camera would.

    spectrobot-listen --camera.source.type=soundcard --camera.source.device="USB Audio" --gain_db=20
    spectrobot-listen --camera.source.type=soundcard --camera.source.sample_rate=192000 \\
        --band_low=25000 --band_high=45000 --shift_hz=24000       # 25-45 kHz played as 1-21 kHz

All filters stream with kept state, so block boundaries are inaudible; lost samples are played as silence
of their length (up to `MAX_FILL_S`), so the sound stays in time with the robot.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

import numpy as np
from scipy import signal

from ..checks import number_problem
from ..config import SpectrobotCameraConfig
from ..errors import DeviceNotConnectedError
from ..sources.base import Source, Subscription, acquire_source, check_rate, contiguous_runs, release_source
from ..sources.soundcard import portaudio, resolve_device, stream_closed, stream_opened, supported_rates
from .common import parse_config, run_tool

PROG = "spectrobot-listen"
log = logging.getLogger(__name__)

MAX_GAIN_DB = 80.0
MAX_DIVIDE = 16
OUTPUT_RETRY_S = 1.0  # a lost output (headphones unplugged) is tried again this often
MAX_FILL_S = 1.0  # a longer gap restarts the filters instead of playing that much silence
BANDPASS_ORDER = 4  # per edge (Butterworth): 24 dB/octave
ANTIALIAS_ORDER = 8  # elliptic, 0.1 dB ripple, STOPBAND_DB down: the decimation's low-pass
STOPBAND_DB = 80.0  # anti-alias and image rejection
MAX_RATIO_TERMS = 1000  # output_rate / sample_rate as a fraction up/down with terms below this
AUDIBLE_FRACTION = 0.45  # of the output rate: the resampler's passband ends here


@dataclass
class ListenConfig:
    """What to play and how; `camera` is the tactile camera as in the recording's --robot.cameras."""

    camera: SpectrobotCameraConfig = field(default_factory=SpectrobotCameraConfig)
    output: str = "default"  # output device: index, name or a unique part of it (python -m sounddevice lists them)
    output_rate: float = 48_000.0  # S/s of the output stream
    output_channels: int = 2  # the mono sound goes to every channel
    gain_db: float = 0.0  # dB applied to the filtered signal (in the source's unit: FS full scale plays as full scale)
    band_low: float | None = None  # Hz, lower band edge; None: the camera's f_min (0: no high-pass)
    band_high: float | None = None  # Hz, upper band edge; None: the camera's band top, or what the output carries
    shift_hz: float = 0.0  # Hz: the band moves down by this much (heterodyne); 0: played as it is
    divide: int = 1  # every frequency divided by this (frequency division: 20-100 kHz / 5 = 4-20 kHz); 1: off
    latency_s: float = 0.2  # output buffer: a longer one survives a busier machine, a shorter one lags less
    seconds: float | None = None  # stop after this long; None: until Ctrl-C

    def __post_init__(self) -> None:
        problems = self.problems()
        if problems:
            raise ValueError("Invalid listen settings: " + "; ".join(problems))

    @property
    def band(self) -> tuple[float, float]:
        settings = self.camera.spectrogram_settings()
        low = float(self.camera.f_min) if self.band_low is None else float(self.band_low)
        if self.band_high is not None:
            return low, float(self.band_high)
        # by default the whole camera band, cut where the output cannot carry it (a 48 kS/s card into 48 kS/s)
        carried = AUDIBLE_FRACTION * float(self.output_rate) * self.divide + float(self.shift_hz)
        return low, min(float(settings.band_max), carried)

    def problems(self) -> list[str]:
        problems = [msg for msg in (
            number_problem("output_rate", self.output_rate, 8_000, 768_000, unit="S/s"),
            number_problem("output_channels", self.output_channels, 1, 32, integer=True),
            number_problem("gain_db", self.gain_db, -MAX_GAIN_DB, MAX_GAIN_DB, unit="dB"),
            number_problem("latency_s", self.latency_s, 0.01, 5.0, unit="s"),
            None if self.seconds is None else number_problem("seconds", self.seconds, 0, low_open=True, unit="s"),
            number_problem("shift_hz", self.shift_hz, 0, unit="Hz"),
            number_problem("divide", self.divide, 1, MAX_DIVIDE, integer=True),
        ) if msg is not None]
        if not problems and self.divide > 1 and self.shift_hz:
            problems.append(f"shift_hz={self.shift_hz:g} and divide={self.divide} are invalid together: use one "
                            "of them (shift moves a slice of the band, divide compresses the whole band)")
        if not isinstance(self.output, str | int) or not str(self.output).strip():
            problems.append(f"output={self.output!r} is invalid: give the output device's index, name or a unique "
                            "part of it, or 'default'")
        nyquist = self.camera.sample_rate / 2.0
        for name in ("band_low", "band_high"):
            value = getattr(self, name)
            if value is not None and (msg := number_problem(name, value, 0, nyquist, unit="Hz")) is not None:
                problems.append(msg + f" (the Nyquist frequency of source.sample_rate={self.camera.sample_rate:g})")
        if problems:
            return problems
        low, high = self.band
        if not low < high:
            problems.append(f"band_low={low:g} and band_high={high:g} are invalid: band_low must be below band_high")
            return problems
        shift = float(self.shift_hz)
        if shift and not (high - low) / 2 < shift <= low:
            problems.append(
                f"shift_hz={shift:g} is invalid for the band {low:g}-{high:g} Hz: it must be at most band_low (the "
                f"band would fold over 0 Hz) and above half the band's width, {(high - low) / 2:g} Hz (the mixing "
                "image would land in the band); narrow the band or move the shift")
        top = AUDIBLE_FRACTION * float(self.output_rate)
        if self.divide > 1:
            if high / self.divide > top:
                problems.append(
                    f"band_high={high:g} with divide={self.divide} plays up to {high / self.divide:g} Hz, above what "
                    f"output_rate={self.output_rate:g} carries ({top:g} Hz): raise divide to "
                    f"{math.ceil(high / top)} or lower band_high")
            return problems
        if high - shift > top:
            problems.append(
                f"band_high={high:g} with shift_hz={shift:g} plays up to {high - shift:g} Hz, above what "
                f"output_rate={self.output_rate:g} carries ({top:g} Hz): lower band_high, raise shift_hz (e.g. "
                f"shift_hz={max(low, high - top):g} with band_low >= {max(0.0, 2 * (high - top) - high):g}) or "
                "raise output_rate")
        return problems


# what a camera's `listen` mapping may set: everything but the camera itself and the tool's run time
LISTEN_FIELDS = ("output", "output_rate", "output_channels", "gain_db", "band_low", "band_high", "shift_hz",
                 "divide", "latency_s")


# ---- the streaming signal chain (pure numerics) -------------------------------------------------------------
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
    """A Kaiser-window low-pass at `cutoff_hz`, transition up to the lower Nyquist frequency (at least 10 % of
    the cutoff), stop band `STOPBAND_DB` down."""
    ratio = Fraction(rate_out / rate_in).limit_denominator(MAX_RATIO_TERMS)
    up, down = ratio.numerator, ratio.denominator
    fs_up = rate_in * up
    nyquist = min(rate_in, rate_out) / 2.0
    cutoff = min(cutoff_hz, AUDIBLE_FRACTION * 2 * nyquist)
    width = max(nyquist - cutoff, 0.1 * cutoff)  # transition band, Hz
    numtaps, beta = signal.kaiserord(STOPBAND_DB, width / (fs_up / 2))
    numtaps |= 1
    taps = signal.firwin(numtaps, min(cutoff + width / 2, 0.999 * fs_up / 2), window=("kaiser", beta), fs=fs_up) * up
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
        y, self._zi[name] = signal.sosfilt(sos, x, zi=self._zi[name])
        return y

    def process(self, x: np.ndarray) -> np.ndarray:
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


# ---- playing a live source ------------------------------------------------------------------------------------
class AudioOutputError(DeviceNotConnectedError):
    """The audio output refused the stream (its rate or channels) or went away."""


class Listener:
    """Subscribes to the camera's shared source connection and plays it to an output device, in a thread."""

    def __init__(self, cfg: ListenConfig) -> None:
        self.cfg = cfg
        self.camera = cfg.camera
        self.sonifier = Sonifier(self.camera.sample_rate, cfg.output_rate, cfg.band, cfg.shift_hz, cfg.gain_db,
                                 cfg.divide)
        self.played = 0  # output frames written
        self.filled = 0  # source samples lost on the way, played as silence
        self.restarts = 0  # gaps too long to fill: the filters started afresh
        self.underflows = 0  # writes the output device reported it had run dry before
        self.error: BaseException | None = None
        self.output_losses = 0  # times the output failed while playing (each tried again until it answered)
        self._retry_at = 0.0
        self._sd: Any = None
        self._device: dict[str, Any] | None = None
        self._source: Source | None = None
        self._sub: Subscription | None = None
        self._stream: Any = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._next: int | None = None

    def __str__(self) -> str:
        source, channel = self.camera.source, self.camera.channel_list[0]
        return f"{PROG}({source.type} {source.spec().address}, channel {channel!r} -> {self.cfg.output!r})"

    def start(self) -> None:
        sd = portaudio()
        spec = self.camera.source.spec()
        source = acquire_source(spec, self.camera.source.source_class())
        stream_ok = False
        try:
            # the camera's first image channel (its R plane with several `channels`), as calibrate takes it
            sub = source.subscribe(self.camera.channel_list[0], self.camera.source.channel_options(), max_seconds=2.0)
            try:
                check_rate(sub, self.camera.sample_rate, str(self))
                device = resolve_device(sd, self.cfg.output, kind="output")
                stream = self._open(sd, device)
                stream_opened()
                stream_ok = True
                self._start(sd, stream, device)
            except BaseException:
                source.unsubscribe(sub)
                raise
        except BaseException:
            if stream_ok:
                stream.close(ignore_errors=True)
                stream_closed()
            release_source(source)
            raise
        self._source, self._sub, self._stream, self._sd, self._device = source, sub, stream, sd, device
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="spectrobot-listen", daemon=True)
        self._thread.start()

    def _open(self, sd: Any, device: dict[str, Any]) -> Any:
        try:
            return sd.OutputStream(device=device["index"], samplerate=self.cfg.output_rate,
                                   channels=self.cfg.output_channels, dtype="float32", latency=self.cfg.latency_s)
        except sd.PortAudioError as exc:
            raise self._refused(sd, device, exc) from None

    def _start(self, sd: Any, stream: Any, device: dict[str, Any]) -> None:
        try:
            stream.start()
        except sd.PortAudioError as exc:
            raise self._refused(sd, device, exc) from None

    def _refused(self, sd: Any, device: dict[str, Any], exc: BaseException) -> AudioOutputError:
        try:
            rates = supported_rates(sd, device["index"], self.cfg.output_channels, kind="output")
        except Exception:  # the device is gone altogether
            rates = []
        accepts = f"it accepts {', '.join(map(str, rates))} S/s" if rates else "it accepts none of the standard rates"
        return AudioOutputError(f"output={self.cfg.output!r} ({device['name']!r}) refuses output_rate="
                                f"{self.cfg.output_rate:g} with output_channels={self.cfg.output_channels} "
                                f"({' '.join(str(exc).split())}); {accepts} (or it was unplugged)")

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        if self._stream is not None:
            try:
                self._stream.close(ignore_errors=True)
            finally:
                stream_closed()
            self._stream = None
        if self._source is not None and self._sub is not None:
            self._source.unsubscribe(self._sub)
            release_source(self._source)
        self._source = self._sub = None

    def wait(self, seconds: float | None) -> None:
        """Until `seconds` have passed, the stream failed, or Ctrl-C."""
        deadline = None if seconds is None else time.monotonic() + seconds
        while self._thread is not None and self._thread.is_alive():
            remaining = None if deadline is None else deadline - time.monotonic()
            if remaining is not None and remaining <= 0:
                return
            self._thread.join(timeout=0.2 if remaining is None else min(0.2, remaining))

    @property
    def stats(self) -> dict[str, Any]:
        return {"played_frames": self.played, "played_s": self.played / self.cfg.output_rate,
                "filled_samples": self.filled, "restarts": self.restarts, "underflows": self.underflows,
                "clipped": self.sonifier.clipped, "nonfinite": self.sonifier.nonfinite}

    def _run(self) -> None:
        assert self._sub is not None and self._stream is not None
        try:
            try:
                self._prime()
            except self._sd.PortAudioError as exc:
                self._lost_output(exc)
            while not self._stop.is_set():
                blocks = self._sub.read(timeout=0.1)
                if self._stream is None and not self._reopen():
                    continue  # the output is gone: the source is still read (its queue stays short)
                try:
                    for first, _, data in contiguous_runs([(b.first_index, None, b.data) for b in blocks]):
                        self._play(self._fill(first) + [data])
                except self._sd.PortAudioError as exc:  # headphones unplugged: tried again, said once
                    self._lost_output(exc)
        except Exception as exc:  # the source's fault (unplugged): reported by wait()/main
            self.error = exc
            log.warning("%s: %s", self, exc)

    def _prime(self) -> None:
        """A full buffer of silence before the first block: jitter does not run the output dry."""
        silence = np.zeros((int(self.cfg.latency_s * self.cfg.output_rate), self.cfg.output_channels), np.float32)
        self._stream.write(silence)

    def _lost_output(self, exc: BaseException) -> None:
        self.output_losses += 1
        log.warning("%s: the audio output failed (%s); playing stops until it answers again (tried every %g s)",
                    self, " ".join(str(exc).split()), OUTPUT_RETRY_S)
        stream, self._stream = self._stream, None
        try:
            stream.close(ignore_errors=True)
        finally:
            stream_closed()
        self._retry_at = time.monotonic() + OUTPUT_RETRY_S

    def _reopen(self) -> bool:
        if time.monotonic() < self._retry_at:
            return False
        self._retry_at = time.monotonic() + OUTPUT_RETRY_S
        try:
            stream = self._open(self._sd, resolve_device(self._sd, self.cfg.output, kind="output"))
        except Exception:
            return False
        stream_opened()
        try:
            stream.start()
            self._stream = stream
            self._prime()
        except Exception:
            self._stream = None
            stream.close(ignore_errors=True)
            stream_closed()
            return False
        self._next = None
        self.sonifier.reset()
        log.warning("%s: the audio output answers again; playing", self)
        return True

    def _fill(self, first: int) -> list[np.ndarray]:
        """Silence for the samples lost before `first`, or a restart of the filters if the gap is long."""
        gap = 0 if self._next is None else first - self._next
        self._next = first
        if gap <= 0:
            return []
        if gap > MAX_FILL_S * self.camera.sample_rate:
            self.sonifier.reset()
            self.restarts += 1
            return []
        self.filled += gap
        return [np.zeros(gap)]

    def _play(self, parts: list[np.ndarray]) -> None:
        x = np.concatenate(parts)
        self._next = (self._next or 0) + len(parts[-1])
        y = self.sonifier.process(x).astype(np.float32)
        if not len(y):
            return
        if self._stream.write(np.repeat(y[:, None], self.cfg.output_channels, axis=1)):
            self.underflows += 1
        self.played += len(y)


def main(argv: list[str] | None = None) -> None:
    def body() -> int:
        cfg = parse_config(ListenConfig, argv)
        listener = Listener(cfg)
        listener.start()
        low, high = cfg.band
        print(f"{PROG}: playing {cfg.camera.source.type} {cfg.camera.source.spec().address!r} channel "
              f"{cfg.camera.channel_list[0]!r}, {low:g}-{high:g} Hz"
              f"{f' shifted down {cfg.shift_hz:g} Hz' if cfg.shift_hz else ''}"
              f"{f' divided by {cfg.divide}' if cfg.divide > 1 else ''}, gain {cfg.gain_db:+g} dB, to "
              f"{cfg.output!r} at {cfg.output_rate:g} S/s; Ctrl-C stops", flush=True)
        try:
            listener.wait(cfg.seconds)
        finally:
            listener.stop()
            stats = listener.stats
            print(f"{PROG}: played {stats['played_s']:.1f} s; {stats['filled_samples']} lost samples played as "
                  f"silence, {stats['underflows']} output underflows, {stats['clipped']} clipped samples"
                  + (" (lower gain_db)" if stats["clipped"] else "")
                  + (f"; {stats['nonfinite']} NaN/inf samples played as silence" if stats["nonfinite"] else "")
                  + (f"; the output failed {listener.output_losses} time(s)" if listener.output_losses else ""))
        if listener.error is not None:
            raise listener.error
        return 0

    run_tool(PROG, body)


if __name__ == "__main__":
    main()
