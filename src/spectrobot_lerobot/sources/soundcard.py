"""A USB sound card (audio interface) as a tactile source, through PortAudio (the `sounddevice` package).

The cheapest chain: a piezo disk or contact microphone into the line, instrument or mic input of any
audio interface (10-100 EUR, 44.1-192 kS/s, 16-24 bit). One `SoundcardSource` is one open PortAudio input
stream on one device; cameras on several channels of the card share it (one stream, one reader thread).

Samples are reported in FS, the fraction of the converter's full scale (+-1.0 is digital full scale),
or in volts when the channel's `full_scale_v` (the input's peak voltage at full scale, from the
interface's manual or a measurement) is given; only then does a sensor preset's `sensitivity` apply.

Sample indices count frames as the stream delivers them. Two things can lose frames, and both become an
index gap of their length: an input overflow that PortAudio reports (the driver's buffer overran; its
length is estimated from PortAudio's ADC timestamps against the frame count, see `StreamClock`), and
frames the reader could not take in time (our bounded hand-over queue was full; counted exactly).

`sounddevice` is imported only when a camera connects (or `spectrobot-find` asks), so the config
decodes and validates without it.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from collections.abc import Hashable, Mapping
from dataclasses import dataclass
from types import ModuleType
from typing import Any

import numpy as np

from ..checks import number_problem
from ..errors import SourceConfigError, SourceConnectionError, SourceLostError
from .base import (
    ChannelInfo,
    SampleStorage,
    Source,
    SourceConfig,
    SourceSpec,
    channel_index,
    contiguous_runs,
    open_sources,
)
from .portaudio import (
    INSTALL_HINT,
    close_stream,
    portaudio,
    refresh_devices,
    resolve_device,
    stream_opened,
    supported_rates,
)

log = logging.getLogger(__name__)

UNIT_FS = "FS"  # fraction of the converter's full scale
UNIT_V = "V"
DEFAULT_RATE = 48_000.0
MAX_RATE = 768_000.0  # the fastest audio interfaces; PortAudio refuses what the device cannot do
MAX_CHANNELS = 64
DEFAULT_CHANNELS = 8  # opened when `channels` is not set: all inputs of a card, at most this many
MAX_FULL_SCALE_V = 100.0
LOST_AFTER_S = 0.5  # no callback for this long (a capture stream never pauses): the interface is gone
FIRST_BLOCK_S = 2.0  # a stream's first block may take longer (a sound server filling its buffer)
QUEUE_SECONDS = 2.0  # hand-over queue between PortAudio's thread and ours; beyond it frames are dropped
CLOCK_WINDOW = 64  # callbacks whose ADC-time offsets estimate the stream clock (median: jitter-proof)


def parse_channel(channel: str | int, label: str = "source.channel") -> int:
    """0, 1, ... or 'ch0', 'in0' (any case)."""
    if (index := channel_index(channel, MAX_CHANNELS, ("ch", "in"))) is not None:
        return index
    raise SourceConfigError(f"{label}={channel!r} is invalid for source type 'soundcard': give the input "
                            f"channel as 0..{MAX_CHANNELS - 1} (also 'ch0' or 'in0'), 0 is the first (left) input")


# ---- the config --------------------------------------------------------------------------------------
@SourceConfig.register_subclass("soundcard")
@dataclass(kw_only=True)
class SoundcardSourceConfig(SourceConfig):
    """`source: {type: soundcard, device: "USB Audio", channel: 0, sample_rate: 48000}`: an audio interface's
    input through PortAudio. Samples in FS (fraction of full scale), or V when `full_scale_v` is set."""

    device: int | str = "default"  # PortAudio input device: index, name or unique part of it (spectrobot-find)
    sample_rate: float = DEFAULT_RATE  # S/s; the stream must run at it (checked against what PortAudio opens)
    channels: int | None = None  # input channels the stream opens (device-wide); None: all, at most 8
    full_scale_v: float | None = None  # input peak volts at digital full scale; set: samples in V, not FS

    backend = "spectrobot_lerobot.sources.soundcard:SoundcardSource"
    channel_parser = staticmethod(parse_channel)
    chain = "soundcard"
    max_rate = MAX_RATE
    install_hint = INSTALL_HINT
    nothing_found = ("PortAudio lists no audio input (is the card plugged in? `python -m sounddevice` shows what "
                     "PortAudio sees)")
    address_field = "device"

    def problems(self) -> list[str]:
        problems = super().problems()
        device = self.device
        if isinstance(device, bool) or not isinstance(device, int | str) or (isinstance(device, int) and device < 0) \
                or (isinstance(device, str) and not device.strip()):
            problems.append(f"source.device={device!r} is invalid for source type 'soundcard': give the input "
                            "device's index, its name or a unique part of it, or 'default' (`spectrobot-find` "
                            "lists them)")
        channel = channel_index(self.channel, MAX_CHANNELS, ("ch", "in"))  # refused (if None) by super()
        if self.channels is not None:
            if (msg := number_problem("source.channels", self.channels, 1, MAX_CHANNELS, integer=True)) is not None:
                problems.append(msg + " (source type 'soundcard'; or leave it unset: all inputs, at most "
                                f"{DEFAULT_CHANNELS})")
            elif channel is not None and channel >= self.channels:
                problems.append(f"source.channel={self.channel!r} is invalid for source type 'soundcard' with "
                                f"source.channels={self.channels}: allowed 0..{self.channels - 1}")
        if self.full_scale_v is not None and (msg := number_problem(
                "source.full_scale_v", self.full_scale_v, 0, MAX_FULL_SCALE_V, low_open=True, unit="V")) is not None:
            problems.append(msg + " (source type 'soundcard': the input's peak voltage at digital full scale; "
                            "unset: samples in FS)")
        return problems

    def spec(self) -> SourceSpec:
        return SourceSpec("soundcard", str(self.device).strip(),
                          {"sample_rate": float(self.sample_rate), "channels": self.channels})

    def channel_options(self) -> dict[str, Any]:
        return {"full_scale_v": None if self.full_scale_v is None else float(self.full_scale_v)}


# ---- sample indices -------------------------------------------------------------------------------------
class StreamClock:
    """Sample indices for the blocks of a capture stream.

    A block's index is the count of frames before it, so jitter in the host's timestamps never moves a
    sample. Only when PortAudio flags an input overflow is time consulted: the frames the driver lost
    are the distance, in samples, between the block's ADC time and where the count says it should be,
    the latter anchored on the median offset of the last `CLOCK_WINDOW` blocks (so one late timestamp
    does not make a gap; the sound card's crystal drifts from the host clock by far less per window).
    """

    def __init__(self, sample_rate: float, window: int = CLOCK_WINDOW) -> None:
        self.sample_rate = float(sample_rate)
        self.next_index = 0
        self.overflows = 0
        self.overflow_samples = 0
        self.unmeasured_overflows = 0  # flagged without a usable timestamp: counted, length unknown
        self._offsets: deque[float] = deque(maxlen=window)

    def place(self, frames: int, adc_time: float, overflow: bool) -> int:
        """First index of a block of `frames` captured at `adc_time` (s, PortAudio's stream clock)."""
        gap = 0
        usable = math.isfinite(adc_time) and adc_time > 0
        if overflow:
            self.overflows += 1
            if usable and self._offsets:
                expected = self.next_index / self.sample_rate + float(np.median(self._offsets))
                gap = max(1, round((adc_time - expected) * self.sample_rate))  # flagged: at least one lost
                self.overflow_samples += gap
            else:
                self.unmeasured_overflows += 1
        first = self.next_index + gap
        if usable:
            self._offsets.append(adc_time - first / self.sample_rate)
        self.next_index = first + frames
        return first

    def skip(self, frames: int) -> None:
        """Frames that arrived but were dropped on our side: an exact gap."""
        self.next_index += frames


# ---- the source -------------------------------------------------------------------------------------------
class SoundcardSource(Source):
    """One PortAudio input stream on one audio interface, shared by the cameras on its channels."""

    type = "soundcard"
    poll_interval_s = 0.05

    def __init__(self, spec: SourceSpec) -> None:
        super().__init__(spec)
        self.requested_rate = float(spec.options["sample_rate"])
        self.requested_channels: int | None = spec.options.get("channels")
        self.sample_rate = self.requested_rate
        self.channels = 0
        self.device: dict[str, Any] | None = None
        self._sd: ModuleType | None = None
        self._stream: Any = None
        self._started = False
        self._keys: set[tuple[int, float | None]] = set()
        self._cond = threading.Condition()  # guards the hand-over queue and the counters below
        self._queue: deque[tuple[int, np.ndarray]] = deque()
        self._queued = 0
        self._max_queued = 0
        self._clock = StreamClock(self.sample_rate)
        self._dropped = 0
        self._callbacks = 0
        self._last_callback = 0.0
        self._finished = False
        self._closing = False
        self._lost_error: SourceLostError | None = None

    @property
    def label(self) -> str:
        return f"soundcard {self.device['name'] if self.device else self.spec.address!r}"

    @property
    def stats(self) -> dict[str, Any]:
        """Stream counters for frame info: overflows PortAudio reported and the samples they lost (estimated
        from ADC time), dropped_samples (our queue was full: exact), lost_samples (both), callbacks."""
        clock = self._clock
        return {"device": self.device["name"] if self.device else self.spec.address, "sample_rate": self.sample_rate,
                "channels": self.channels, "overflows": clock.overflows, "overflow_samples": clock.overflow_samples,
                "unmeasured_overflows": clock.unmeasured_overflows, "dropped_samples": self._dropped,
                "lost_samples": clock.overflow_samples + self._dropped, "callbacks": self._callbacks,
                "connected": self._stream is not None and self._lost_error is None}

    # ---- lifecycle ------------------------------------------------------------------------------------
    def _connect(self) -> None:
        sd = portaudio()
        self._sd = sd
        refresh_devices(sd)
        device = resolve_device(sd, self.spec.address)
        available = int(device["max_input_channels"])
        channels = self.requested_channels or min(available, DEFAULT_CHANNELS)
        name = device["name"]
        if channels > available:
            raise SourceConfigError(f"soundcard {name!r}: source.channels={channels} is invalid: the device has "
                                    f"{available} input channel{'s' if available != 1 else ''}")
        rate = self.requested_rate
        try:
            sd.check_input_settings(device=device["index"], channels=channels, dtype="float32", samplerate=rate)
        except sd.PortAudioError as exc:
            rates = supported_rates(sd, device["index"], channels)
            raise SourceConfigError(
                f"soundcard {name!r} refuses sample_rate={rate:g} with {channels} channel(s) ({exc}); it accepts "
                f"{', '.join(map(str, rates)) or 'none of the standard rates'} S/s") from exc
        self.device, self.channels = device, channels
        self._clock = StreamClock(rate)
        self._max_queued = max(1, int(QUEUE_SECONDS * rate))
        self._finished = self._closing = False
        self._lost_error = None
        try:
            stream = sd.InputStream(device=device["index"], channels=channels, samplerate=rate, dtype="float32",
                                    callback=self._callback, finished_callback=self._on_finished)
        except (sd.PortAudioError, ValueError) as exc:  # busy, vanished since the listing, refused settings
            raise SourceConnectionError(f"soundcard {name!r}: PortAudio could not open the input stream "
                                        f"({type(exc).__name__}: {exc}); is another program using it?") from exc
        stream_opened()
        self._stream = stream
        self.sample_rate = float(stream.samplerate)  # what it really runs at; the camera checks it

    def _disconnect(self) -> None:
        stream, self._stream = self._stream, None
        self._closing = True
        if stream is not None:
            close_stream(stream)
        self._started = False

    # ---- channels -------------------------------------------------------------------------------------
    def _add_channel(self, channel: str | int, options: Mapping[str, Any]) -> ChannelInfo:
        ch = parse_channel(channel)
        if ch >= self.channels:
            raise SourceConfigError(
                f"source.channel={channel!r} is invalid for {self.label}: the stream opens {self.channels} channel(s), "
                f"0..{self.channels - 1} (the device has {self.device['max_input_channels'] if self.device else '?'}); "
                "set source.channels to open more")
        full_scale = options.get("full_scale_v")
        key = (ch, None if full_scale is None else float(full_scale))
        with self._lock:
            self._keys.add(key)
            self._start()
        return ChannelInfo(key=key, name=f"in{ch}", sample_rate=self.sample_rate,
                           unit=UNIT_FS if full_scale is None else UNIT_V,
                           storage=SampleStorage("float32", key[1]))  # PortAudio's float32, times full_scale_v

    def _start(self) -> None:
        """Start capturing at the first subscription (no sample is captured for nobody)."""
        if self._started:
            return
        if self._stream is None:
            raise self._lost_error or SourceLostError(f"{self.label} is not connected")
        self._last_callback = time.monotonic()
        self._stream.start()
        self._started = True

    def _remove_channel(self, key: Hashable) -> None:
        with self._lock:
            self._keys.discard(key)  # the stream keeps running: restarting it would break the index line

    # ---- PortAudio's thread -----------------------------------------------------------------------------
    def _callback(self, indata: np.ndarray, frames: int, time_info: Any, status: Any) -> None:
        """Called by PortAudio for each captured block: stamp it and hand it over, never blocking."""
        now = time.monotonic()
        overflow = bool(status.input_overflow)
        with self._cond:
            self._callbacks += 1
            self._last_callback = now
            if self._queued + frames > self._max_queued:  # the reader is behind: drop, as an exact gap
                self._clock.place(frames, time_info.inputBufferAdcTime, overflow)
                self._dropped += frames
                return
            first = self._clock.place(frames, time_info.inputBufferAdcTime, overflow)
            self._queue.append((first, indata.copy()))
            self._queued += frames
            self._cond.notify()

    def _on_finished(self) -> None:
        with self._cond:
            self._finished = True
            self._cond.notify()

    # ---- our reader thread ------------------------------------------------------------------------------
    def _poll(self) -> None:
        if self._lost_error is not None:
            raise self._lost_error
        with self._cond:
            if not self._queue and not self._finished:
                self._cond.wait(self.poll_interval_s)
            blocks = list(self._queue)
            self._queue.clear()
            self._queued = 0
            finished, last = self._finished, self._last_callback
        if blocks:
            with self._lock:
                keys = sorted(self._keys, key=str)
            for first, _, data in contiguous_runs([(f, None, d) for f, d in blocks]):
                for key in keys:
                    ch, full_scale = key
                    column = data[:, ch].astype(np.float64)
                    if full_scale is not None:
                        column *= full_scale
                    self._publish(key, column, first, first / self.sample_rate, self.sample_rate)
            return
        if self._closing or not self._started:
            return
        silent = time.monotonic() - last
        if finished or silent > (LOST_AFTER_S if self._callbacks else FIRST_BLOCK_S):
            why = "PortAudio ended the stream" if finished else f"no samples for {silent:.1f} s"
            self._lost_error = SourceLostError(
                f"{self.label}: the interface stopped delivering ({why}); unplugged? Plug it back in, then "
                "reconnect the camera (disconnect(), connect())")
            raise self._lost_error

    # ---- discovery ----------------------------------------------------------------------------------------
    @classmethod
    def find(cls) -> list[dict[str, Any]]:
        sd = portaudio()
        refresh_devices(sd)
        busy = {address for type_, address in open_sources() if type_ == cls.type}
        found = []
        for dev in (dict(d) for d in sd.query_devices()):
            n = int(dev["max_input_channels"])
            if n <= 0:
                continue
            in_use = dev["name"] in busy or str(dev["index"]) in busy
            rates = [] if in_use else supported_rates(sd, dev["index"])
            rate = float(dev["default_samplerate"])
            hostapi = sd.query_hostapis(dev["hostapi"])["name"]
            detail = "in use by this process" if in_use else f"rates {', '.join(map(str, rates)) or 'unknown'} S/s"
            found.append({
                "id": f"soundcard:{dev['name']}",
                "name": f"{dev['name']} ({hostapi}, device {dev['index']}): {n} input channel{'s' if n != 1 else ''} "
                        f"(channel: 0..{n - 1}), default {rate:g} Hz, {detail}",
                "channels": n, "rates": rates, "default_samplerate": rate,
                "settings": {"type": "soundcard", "device": dev["name"], "channel": 0, "sample_rate": rate}})
        return found
