"""Listening: play a camera's source live to an audio output while the operator teleoperates.

The paper let its operators listen to the vibration. `ListenSettings` says what to play and how (a
camera's `listen` setting, and `spectrobot-listen`'s options); `Listener` subscribes to the camera's shared
source connection (`acquire_source` with the camera's source spec) and plays it through the streaming chain
of dsp/sonify.py to a PortAudio output. Inside a process that already streams that camera it adds no second
device connection; on its own it opens the device as a camera would. Lost samples are played as silence of
their length (up to `MAX_FILL_S`), so the sound stays in time with the robot.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass, fields
from typing import Any, ClassVar

import numpy as np

from .checks import number_problem
from .dsp.sonify import AUDIBLE_FRACTION, MAX_DIVIDE, MAX_GAIN_DB, Sonifier
from .errors import DeviceNotConnectedError, SourceConnectionError
from .sources.base import (
    Source,
    SourceConfig,
    Subscription,
    acquire_source,
    check_rate,
    contiguous_runs,
    release_source,
)
from .sources.portaudio import close_stream, portaudio, resolve_device, stream_opened, supported_rates

log = logging.getLogger(__name__)

NAME = "spectrobot-listen"  # how a listener names itself in messages (the tool's name)
OUTPUT_RETRY_S = 1.0  # a lost output (headphones unplugged) is tried again this often
MAX_FILL_S = 1.0  # a longer gap restarts the filters instead of playing that much silence


@dataclass(kw_only=True)
class ListenSettings:
    """What to play and how: a camera's `listen: {output: default, gain_db: 20}`. The band defaults follow
    the camera it listens to (`band_for()`), and so do the checks that need its rate (`camera_problems()`)."""

    output: str = "default"  # output device: index, name or a unique part of it (python -m sounddevice lists them)
    output_rate: float = 48_000.0  # S/s of the output stream
    output_channels: int = 2  # the mono sound goes to every channel
    gain_db: float = 0.0  # dB applied to the filtered signal (in the source's unit: FS full scale plays as full scale)
    band_low: float | None = None  # Hz, lower band edge; None: the camera's f_min (0: no high-pass)
    band_high: float | None = None  # Hz, upper band edge; None: the camera's band top, or what the output carries
    shift_hz: float = 0.0  # Hz: the band moves down by this much (heterodyne); 0: played as it is
    divide: int = 1  # every frequency divided by this (frequency division: 20-100 kHz / 5 = 4-20 kHz); 1: off
    latency_s: float = 0.2  # output buffer: a longer one survives a busier machine, a shorter one lags less

    #: how a refused value is introduced: the settings' name in a camera config
    error_prefix: ClassVar[str] = "listen: "

    def __post_init__(self) -> None:
        problems = self.problems()
        if problems:
            raise ValueError(self.error_prefix + "; ".join(problems))

    @classmethod
    def field_names(cls) -> list[str]:
        return [f.name for f in fields(ListenSettings)]

    def problems(self) -> list[str]:
        """What is wrong whatever the camera: each message names the field, the value and what is allowed."""
        problems = [msg for msg in (
            number_problem("output_rate", self.output_rate, 8_000, 768_000, unit="S/s"),
            number_problem("output_channels", self.output_channels, 1, 32, integer=True),
            number_problem("gain_db", self.gain_db, -MAX_GAIN_DB, MAX_GAIN_DB, unit="dB"),
            number_problem("latency_s", self.latency_s, 0.01, 5.0, unit="s"),
            number_problem("shift_hz", self.shift_hz, 0, unit="Hz"),
            number_problem("divide", self.divide, 1, MAX_DIVIDE, integer=True),
        ) if msg is not None]
        if not problems and self.divide > 1 and self.shift_hz:
            problems.append(f"shift_hz={self.shift_hz:g} and divide={self.divide} are invalid together: use one "
                            "of them (shift moves a slice of the band, divide compresses the whole band)")
        if isinstance(self.output, bool) or not isinstance(self.output, str | int) or not str(self.output).strip():
            problems.append(f"output={self.output!r} is invalid: give the output device's index, name or a unique "
                            "part of it, or 'default'")
        return problems

    def band_for(self, f_min: float, band_max: float) -> tuple[float, float]:
        """(low, high) Hz played, for a camera showing f_min..band_max."""
        low = float(f_min) if self.band_low is None else float(self.band_low)
        if self.band_high is not None:
            return low, float(self.band_high)
        # by default the whole camera band, cut where the output cannot carry it (a 48 kS/s card into 48 kS/s)
        carried = AUDIBLE_FRACTION * float(self.output_rate) * self.divide + float(self.shift_hz)
        return low, min(float(band_max), carried)

    def camera_problems(self, sample_rate: float, f_min: float, band_max: float) -> list[str]:
        """What is wrong for a camera of `sample_rate` S/s showing f_min..band_max (after `problems()`)."""
        problems = []
        nyquist = sample_rate / 2.0
        for name in ("band_low", "band_high"):
            value = getattr(self, name)
            if value is not None and (msg := number_problem(name, value, 0, nyquist, unit="Hz")) is not None:
                problems.append(msg + f" (the Nyquist frequency of source.sample_rate={sample_rate:g})")
        if problems:
            return problems
        low, high = self.band_for(f_min, band_max)
        if not low < high:
            return [f"band_low={low:g} and band_high={high:g} are invalid: band_low must be below band_high"]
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


class AudioOutputError(DeviceNotConnectedError):
    """The audio output refused the stream (its rate or channels) or went away."""


class Listener:
    """Subscribes to a camera's shared source connection and plays one channel to an output device, in a thread.

    `source` and `channel` are the camera's (its first image channel: the R plane with several `channels`, as
    calibrate takes it); `band` is `ListenSettings.band_for()` for that camera.
    """

    def __init__(self, settings: ListenSettings, source: SourceConfig, channel: int | str,
                 band: tuple[float, float]) -> None:
        self.settings = settings
        self.source_config, self.channel, self.band = source, channel, band
        self.sample_rate = float(source.sample_rate)
        self.sonifier = Sonifier(self.sample_rate, settings.output_rate, band, settings.shift_hz, settings.gain_db,
                                 settings.divide)
        self.played = 0  # output frames written
        self.filled = 0  # source samples lost on the way, played as silence
        self.restarts = 0  # gaps too long to fill: the filters started afresh
        self.underflows = 0  # writes the output device reported it had run dry before
        self.error: BaseException | None = None
        self.output_losses = 0  # times the output failed while playing (each tried again until it answered)
        self._retry_at = 0.0
        self._sd: Any = None
        self._source: Source | None = None
        self._sub: Subscription | None = None
        self._stream: Any = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._next: int | None = None

    def __str__(self) -> str:
        return (f"{NAME}({self.source_config.type} {self.source_config.spec().address}, channel {self.channel!r} "
                f"-> {self.settings.output!r})")

    def start(self) -> None:
        sd = portaudio()
        source = acquire_source(self.source_config.spec(), self.source_config.source_class())
        stream = None
        try:
            sub = source.subscribe(self.channel, self.source_config.channel_options(), max_seconds=2.0)
            try:
                check_rate(sub, self.sample_rate, str(self))
                device = resolve_device(sd, self.settings.output, kind="output")
                stream = self._open(sd, device)
                stream_opened()
                self._start(sd, stream, device)
            except BaseException:
                source.unsubscribe(sub)
                raise
        except BaseException:
            if stream is not None:
                close_stream(stream)
            release_source(source)
            raise
        self._source, self._sub, self._stream, self._sd = source, sub, stream, sd
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="spectrobot-listen", daemon=True)
        self._thread.start()

    def _open(self, sd: Any, device: dict[str, Any]) -> Any:
        s = self.settings
        try:
            stream = sd.OutputStream(device=device["index"], samplerate=s.output_rate, channels=s.output_channels,
                                     dtype="float32", latency=s.latency_s)
        except sd.PortAudioError as exc:
            raise self._refused(sd, device, exc) from None
        return stream

    def _start(self, sd: Any, stream: Any, device: dict[str, Any]) -> None:
        try:
            stream.start()
        except sd.PortAudioError as exc:
            raise self._refused(sd, device, exc) from None

    def _refused(self, sd: Any, device: dict[str, Any], exc: BaseException) -> AudioOutputError:
        s = self.settings
        try:
            rates = supported_rates(sd, device["index"], s.output_channels, kind="output")
        except sd.PortAudioError:  # the device is gone altogether
            rates = []
        accepts = f"it accepts {', '.join(map(str, rates))} S/s" if rates else "it accepts none of the standard rates"
        return AudioOutputError(f"output={s.output!r} ({device['name']!r}) refuses output_rate={s.output_rate:g} "
                                f"with output_channels={s.output_channels} ({' '.join(str(exc).split())}); "
                                f"{accepts} (or it was unplugged)")

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        if self._stream is not None:
            close_stream(self._stream)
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
        return {"played_frames": self.played, "played_s": self.played / self.settings.output_rate,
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
        except Exception as exc:  # the source's fault (unplugged), or a bug: reported by wait()/main
            self.error = exc
            log.warning("%s stopped: %s: %s", self, type(exc).__name__, exc)

    def _prime(self) -> None:
        """A full buffer of silence before the first block: jitter does not run the output dry."""
        s = self.settings
        self._stream.write(np.zeros((int(s.latency_s * s.output_rate), s.output_channels), np.float32))

    def _lost_output(self, exc: BaseException) -> None:
        self.output_losses += 1
        log.warning("%s: the audio output failed (%s); playing stops until it answers again (tried every %g s)",
                    self, " ".join(str(exc).split()), OUTPUT_RETRY_S)
        stream, self._stream = self._stream, None
        close_stream(stream)
        self._retry_at = time.monotonic() + OUTPUT_RETRY_S

    def _reopen(self) -> bool:
        if time.monotonic() < self._retry_at:
            return False
        self._retry_at = time.monotonic() + OUTPUT_RETRY_S
        try:
            stream = self._open(self._sd, resolve_device(self._sd, self.settings.output, kind="output"))
        except (AudioOutputError, SourceConnectionError):  # still refused, or not listed yet: tried again
            return False
        stream_opened()
        try:
            stream.start()
            self._stream = stream
            self._prime()
        except self._sd.PortAudioError:
            self._stream = None
            close_stream(stream)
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
        if gap > MAX_FILL_S * self.sample_rate:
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
        if self._stream.write(np.repeat(y[:, None], self.settings.output_channels, axis=1)):
            self.underflows += 1
        self.played += len(y)
