"""Teensy 4.1 + ADS8688 over USB serial: the ~100 EUR acquisition chain of the paper.

The wire protocol is `docs/teensy-protocol.md` (encoder/decoder and the per-stream header check in
`teensy_protocol.py`); the firmware is `firmware/teensy41_ads8688/`. One `TeensySource` is one open serial
port; the cameras on its channels share it. Their channel set is the union of what they asked for: adding
or removing a channel runs STOP, CONFIG, START on the device, and the host keeps one sample-index line
across such restarts (one index per scan, the same for every channel; a restart is a pause, not a gap,
and the STOP reply's end index turns frames lost just before it into a gap of exactly their scans).

Port I/O is serialised by `_io_lock`, taken through `_port()`: while a thread waits there to run commands,
the reader steps aside instead of taking the lock straight back after its read (it would starve the
command for tens of milliseconds). Decoded samples go into a FIFO that only the reader thread empties into
`_publish`, so blocks reach the cameras in stream order even when a subscribing thread ran the commands
(and read data frames meanwhile) while the reader waited.

Every failure is raised as a new exception (chained to its cause) each time it is reported, so a dead
port polled for hours keeps a traceback of a few frames.
"""

from __future__ import annotations

import contextlib
import errno
import logging
import os
import random
import select
import struct
import threading
import time
from collections import deque
from collections.abc import Hashable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..checks import bool_problem, number_problem, text_problem
from ..errors import (
    DeviceNotConnectedError,
    SourceConfigError,
    SourceConnectionError,
    SourceLostError,
    SourceSdkMissingError,
)
from . import teensy_protocol as tp
from .base import (
    ChannelInfo,
    SampleStorage,
    Source,
    SourceConfig,
    SourceSpec,
    channel_index,
    contiguous_runs,
    import_sdk,
    open_sources,
)

log = logging.getLogger(__name__)

MAX_AGGREGATE_RATE = 500_000.0  # the ADS8688's conversion rate over all channels
DEFAULT_RANGE_V = 10.24
HANDSHAKE_TIMEOUT_S = 2.0  # HELLO: a Teensy just plugged in may still be starting
COMMAND_TIMEOUT_S = 0.5  # every other command: the device answers within 100 ms
FREEZE_TIMEOUT_S = 1.0  # streaming, no frame for this long (or 5 frame periods): the device froze
PROBE_TIMEOUT_S = 0.5
BUSY_GRACE_S = 0.5  # a port locked by a process that is only being started (see _open_port)
PJRC_USB_VID = 0x16C0  # Teensy boards; find() probes only these (and SPECTROBOT_TEENSY_PORTS)
PORTS_ENV = "SPECTROBOT_TEENSY_PORTS"
INSTALL_HINT = "pip install 'lerobot_camera_spectrobot[teensy]'"


def _serial_module() -> Any:
    return import_sdk("serial", "teensy", "pyserial", INSTALL_HINT)


def parse_channel(channel: str | int, label: str = "source.channel") -> int:
    """0..7, or '3', 'ch3', 'AIN3' (any case)."""
    if (index := channel_index(channel, tp.ADC_CHANNELS, ("ain", "ch"))) is not None:
        return index
    raise SourceConfigError(f"{label}={channel!r} is invalid for source type 'teensy': the ADS8688 has "
                            f"channels 0..{tp.ADC_CHANNELS - 1} (also 'ch0'..'ch7' or 'AIN0'..'AIN7')")


def range_problem(range_v: Any, unipolar: Any) -> str | None:
    if bool_problem("source.unipolar", unipolar) is not None:
        return bool_problem("source.unipolar", unipolar)
    code = None
    if number_problem("source.range", range_v) is None:
        code = tp.range_code(float(range_v), unipolar)
    if code is not None:
        return None
    return (f"source.range={range_v!r} (unipolar={unipolar}) is invalid for source type 'teensy': the ADS8688 "
            f"allows +-{', +-'.join(f'{r:g}' for r in tp.BIPOLAR_RANGES_V)} V bipolar or "
            f"0-{', 0-'.join(f'{r:g}' for r in tp.UNIPOLAR_RANGES_V)} V with unipolar: true")


@SourceConfig.register_subclass("teensy")
@dataclass(kw_only=True)
class TeensySourceConfig(SourceConfig):
    """`source: {type: teensy, port: ...}`: a Teensy 4.1 + ADS8688 (firmware/teensy41_ads8688) over USB."""

    port: str = ""  # the Teensy's serial port, e.g. /dev/ttyACM0 (spectrobot-find lists them)
    range: float = DEFAULT_RANGE_V  # ADS8688 input range, V: +-10.24, +-5.12, +-2.56 (0-10.24, 0-5.12 unipolar)
    unipolar: bool = False  # 0..range instead of +-range

    backend = "spectrobot_lerobot.sources.teensy:TeensySource"
    channel_parser = staticmethod(parse_channel)
    install_hint = INSTALL_HINT
    nothing_found = ("no serial port answered the Teensy's HELLO (plugged in, flashed with "
                     "firmware/teensy41_ads8688? name a port: SPECTROBOT_TEENSY_PORTS=/dev/ttyACM0)")
    address_field = "port"
    chain = "teensy"
    max_rate = MAX_AGGREGATE_RATE

    def problems(self) -> list[str]:
        problems = super().problems()
        if text_problem("source.port", self.port, "") is not None:
            problems.append(f"source.port={self.port!r} is invalid for source type 'teensy': give the Teensy's "
                            "serial port, e.g. port: /dev/ttyACM0 (`spectrobot-find` lists them)")
        if (msg := range_problem(self.range, self.unipolar)) is not None:
            problems.append(msg)
        return problems

    def spec(self) -> SourceSpec:
        return SourceSpec("teensy", self.port.strip(), {"sample_rate": float(self.sample_rate)})

    def channel_options(self) -> dict[str, Any]:
        return {"range": float(self.range), "unipolar": self.unipolar}


class _LinkGone(Exception):
    """The port failed under us (unplugged, closed, the device process died); `cause` is pyserial's error."""

    def __init__(self, cause: BaseException) -> None:
        super().__init__(str(cause))
        self.cause = cause


def _open_error(port: str, exc: BaseException) -> SourceConnectionError:
    """What opening the port failed on, in words that say what to do."""
    code = getattr(exc, "errno", None)
    if _held_elsewhere(exc):
        why = ("another program holds the port (a serial monitor, spectrobot-view, another recording); "
               "close it first")
    elif code in (errno.EACCES, errno.EPERM):
        why = "no permission to open it: add your user to the 'dialout' group (Linux) or install PJRC's udev rules"
    else:
        why = "is the Teensy plugged in? `spectrobot-find` lists the ports that answer"
    return SourceConnectionError(f"teensy {port!r}: cannot open the serial port ({exc}); {why}")


def _held_elsewhere(exc: BaseException) -> bool:
    """Whether opening failed on the port's exclusive lock (another process holds it)."""
    return getattr(exc, "errno", None) in (errno.EAGAIN, errno.EWOULDBLOCK)


def _open_port(serial: Any, port: str) -> Any:
    """The port, opened with its exclusive lock. A process forked while this one had the port open (any
    subprocess being started, a DataLoader worker) holds a copy of the locked fd until it execs or exits: a
    lock still held after BUSY_GRACE_S is another program on the port, one held for less is not."""
    deadline = time.monotonic() + BUSY_GRACE_S
    while True:
        try:
            return serial.Serial(port, 115200, timeout=0, write_timeout=1.0, exclusive=True)
        except (serial.SerialException, OSError) as exc:
            if not _held_elsewhere(exc) or time.monotonic() > deadline:
                raise
            time.sleep(0.02)


class _Link:
    """One open port plus its decoder: commands with tokens, frames out. I/O failures raise _LinkGone."""

    def __init__(self, port: str) -> None:
        serial = _serial_module()
        self.port = port
        try:
            # exclusive: a second process on the port (a probe, a viewer) would steal bytes from the stream;
            # timeout 0: read() never blocks, wait() (which wake() ends) does the waiting
            self.serial = _open_port(serial, port)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise _open_error(port, exc) from exc
        self.decoder = tp.FrameDecoder()
        self._token = random.getrandbits(31)  # stale replies from an earlier session never match
        self._wake_r, self._wake_w = os.pipe()  # wake() ends a wait() at once (a stopping reader)
        self._closing = threading.Lock()  # wake() from another thread never writes to a reused fd number

    def close(self) -> None:
        try:
            self.serial.close()
        except Exception as exc:  # closing a vanished port may fail; it is closed either way
            log.debug("teensy: closing %s: %s: %s", self.serial.port, type(exc).__name__, exc)
        with self._closing:
            for fd in (self._wake_r, self._wake_w):
                with contextlib.suppress(OSError):
                    os.close(fd)
            self._wake_w = -1

    def wait(self, timeout: float) -> bool:
        """Whether bytes (or a hang-up) are there to read, waiting up to `timeout` or until wake(); called
        with no lock held. A port closed meanwhile by another thread just ends the wait (read() then tells)."""
        try:
            ready = select.select([self.serial.fileno(), self._wake_r], [], [], timeout)[0]
            if self._wake_r in ready:
                os.read(self._wake_r, 64)
            return self._wake_r not in ready and bool(ready)
        except (OSError, ValueError, TypeError):
            return True

    def wake(self) -> None:
        with self._closing, contextlib.suppress(OSError):
            if self._wake_w >= 0:
                os.write(self._wake_w, b"\0")

    def read(self, timeout: float = 0.0) -> list[tp.Frame]:
        """Frames decoded from what has arrived, after waiting up to `timeout` for it (0: what is there now;
        a reader that saw the port readable may find its bytes taken by a command meanwhile, and must not
        then wait on a stream that a STOP ended). A hang-up reads as readable and raises _LinkGone."""
        if timeout > 0 and not self.wait(timeout):
            return []
        ser = self.serial
        try:
            data = ser.read(max(1, ser.in_waiting))
            if data and ser.in_waiting:
                data += ser.read(ser.in_waiting)
        except (OSError, TypeError) as exc:  # SerialException is an OSError; TypeError: pyserial, fd gone
            raise _LinkGone(exc) from exc
        return self.decoder.feed(data) if data else []

    def send(self, command: int, payload: bytes = b"") -> int:
        self._token = (self._token + 1) & 0x7FFFFFFF
        try:
            self.serial.write(tp.encode_frame(command, payload, counter=self._token))
        except (OSError, TypeError) as exc:
            raise _LinkGone(exc) from exc
        return self._token


class TeensySource(Source):
    """A Teensy 4.1 running firmware/teensy41_ads8688 on one serial port."""

    type = "teensy"
    poll_interval_s = 0.02

    # ---- lifecycle --------------------------------------------------------------------------------
    def __init__(self, spec: SourceSpec) -> None:
        super().__init__(spec)
        self.port = spec.address
        self.requested_rate = float(spec.options["sample_rate"])
        self.sample_rate = self.requested_rate
        self.hello: tp.Hello | None = None
        self._link: _Link | None = None
        self._io_lock = threading.RLock()
        self._turns = threading.Condition()  # counts the threads waiting in _port() for the port
        self._waiting = 0
        self._channels: dict[int, int] = {}  # channel -> range code, what the device streams
        self._replies: dict[int, tp.Reply] = {}
        self._expected: dict[int, int] = {}  # token -> command, of our commands still unanswered
        self._blocks: deque[tuple[int, int, np.ndarray]] = deque()  # (host index, mask, codes) to publish
        self._stream: tp.StreamTracker | None = None  # the device stream we started, while it runs
        self._offset = 0  # host index of the current stream's scan 0
        self._last_frame = 0.0  # time.monotonic() of the last frame received
        self._frame_period = 0.0  # s between data frames of the current stream
        self._unresponsive = False  # a command timed out, or the stream froze: do not wait on the device
        self._counts = {"device_overflows": 0, "lost_samples": 0, "dropped_frames": 0, "rejected_frames": 0,
                        "stale_frames": 0, "index_resets": 0, "restarts": 0}
        self._lost: tuple[str, BaseException] | None = None  # why the port is gone, and pyserial's error
        self._last_decoder_stats: dict[str, int | None] = {}  # kept when the link closes

    @property
    def stats(self) -> dict[str, Any]:
        """Link counters for frame info: frames, bytes, crc_errors, resyncs, skipped_bytes, foreign_frames,
        device_overflows, lost_samples (scans lost, per channel), dropped_frames (counter gaps),
        rejected_frames (headers that disagreed with their stream), stale_frames, index_resets, restarts,
        stream_start_index (the host index of the current device stream's scan 0) and index_end (the host
        index after the last scan known: scans received + lost_samples, over the connection)."""
        link = self._link  # no lock: a frame-rate caller must not wait for the reader's serial read
        decoder = link.decoder.stats.as_dict() if link else dict(self._last_decoder_stats)
        stream = self._stream
        return {**decoder, **self._counts, "sample_rate": self.sample_rate, "stream_start_index": self._offset,
                "index_end": self._offset + (stream.line_end if stream else 0),
                "channels": sorted(self._channels), "connected": link is not None}

    def _connect(self) -> None:
        link = _Link(self.port)
        self._link = link
        try:
            self.hello = self._handshake()
        except SourceLostError as exc:  # the port died during the handshake: still a failure to connect
            self._close_link()
            raise SourceConnectionError(
                f"teensy {self.port!r}: the port closed during the handshake ({exc.__cause__}); is the Teensy "
                "resetting or being flashed? Plug it in again and reconnect") from exc.__cause__
        except BaseException:
            self._close_link()
            raise

    def _handshake(self) -> tp.Hello:
        hello = tp.parse_hello(self._command(tp.HELLO, timeout=HANDSHAKE_TIMEOUT_S).body)
        if hello.protocol_version != tp.PROTOCOL_VERSION:
            raise self._version_error(hello.protocol_version)
        self._command(tp.STOP)
        result = self._configure(0)  # a rate query: learns the exact achieved rate before any camera asks
        self.sample_rate = result.sample_rate
        return hello

    def close(self) -> None:
        self._stop.set()
        link = self._link
        if link is not None:
            link.wake()  # the reader is in wait(): stop now, not at the end of its poll interval
        super().close()

    def _disconnect(self) -> None:
        with self._port():
            link = self._link
            if link is None:
                return
            try:
                if self._unresponsive:
                    link.send(tp.STOP)  # a device that stopped answering gets its STOP, unwaited
                else:
                    self._command(tp.STOP)
            except (DeviceNotConnectedError, _LinkGone) as exc:  # a vanished device cannot be stopped
                log.debug("teensy %s: STOP on disconnect failed: %s: %s", self.port, type(exc).__name__, exc)
            finally:  # closing is all that is left, whatever went wrong
                self._close_link()

    def _close_link(self) -> None:
        link, self._link = self._link, None
        self._stream = None
        if link is not None:
            self._last_decoder_stats = link.decoder.stats.as_dict()
            link.close()

    # ---- channels -----------------------------------------------------------------------------------
    def _add_channel(self, channel: str | int, options: Mapping[str, Any]) -> ChannelInfo:
        ch = parse_channel(channel)
        range_v, unipolar = options.get("range", DEFAULT_RANGE_V), options.get("unipolar", False)
        if (msg := range_problem(range_v, unipolar)) is not None:
            raise SourceConfigError(msg)
        code = tp.range_code(float(range_v), bool(unipolar))
        assert code is not None
        with self._port():
            if ch in self._channels and self._channels[ch] != code:
                raise SourceConfigError(
                    f"teensy {self.port!r} channel {ch} already streams with range code {self._channels[ch]:#04x}; "
                    f"a second camera asked for range={range_v!r} unipolar={unipolar}: cameras on one channel "
                    "must agree on its range")
            if ch not in self._channels:
                wanted = {**self._channels, ch: code}
                self._check_aggregate(wanted)
                self._restart(wanted)
        span, bipolar = tp.RANGES[code]  # kept as the ADC's codes: tp.codes_to_volts, step for step
        storage = SampleStorage("uint16", span / 65536.0, 32768.0 if bipolar else 0.0)
        return ChannelInfo(key=ch, name=f"AIN{ch}", sample_rate=self.sample_rate, unit="V", storage=storage)

    def _remove_channel(self, key: Hashable) -> None:
        with self._port():
            wanted = {ch: code for ch, code in self._channels.items() if ch != key}
            if self._link is None or self._unresponsive:  # lost or frozen: a camera leaves without waiting
                self._channels = wanted
                return
            try:
                self._restart(wanted)
            except Exception as exc:  # the device may be gone; the camera is leaving anyway
                log.warning("teensy %s: could not drop channel %s: %s: %s", self.port, key, type(exc).__name__, exc)

    def _check_aggregate(self, wanted: Mapping[int, int]) -> None:
        limit = float(self.hello.max_aggregate_rate) if self.hello else MAX_AGGREGATE_RATE
        if len(wanted) * self.sample_rate > limit:
            raise SourceConfigError(
                f"teensy {self.port!r}: channels {sorted(wanted)} at {self.sample_rate:g} S/s need "
                f"{len(wanted) * self.sample_rate:g} S/s; the ADS8688 converts at most {limit:g} S/s over all "
                f"channels: {_fewer_channels(limit, self.sample_rate)}")

    def _restart(self, wanted: Mapping[int, int]) -> None:
        """STOP, CONFIG the channel set, START (nothing to start when no channel is left)."""
        old = dict(self._channels)
        self._command(tp.STOP)
        try:
            self._channels = dict(wanted)
            if wanted:
                mask = sum(1 << ch for ch in wanted)
                result = self._configure(mask)
                if result.sample_rate != self.sample_rate:
                    raise SourceConfigError(f"teensy {self.port!r}: the device changed its rate from "
                                            f"{self.sample_rate:g} to {result.sample_rate:g} S/s")
                self._command(tp.START)
                self._counts["restarts"] += 1
        except SourceConfigError:
            self._channels = old
            if old:  # put the other cameras' stream back as it was
                try:
                    self._configure(sum(1 << ch for ch in old))
                    self._command(tp.START)
                except Exception as exc:  # the failure being raised says more; this one is logged
                    log.warning("teensy %s: could not restore channels %s: %s: %s", self.port, sorted(old),
                                type(exc).__name__, exc)
            raise

    def _configure(self, mask: int) -> tp.ConfigResult:
        reply = self._command(tp.CONFIG, tp.pack_config(mask, self._channels, self.requested_rate), check=False)
        if not reply.ok:
            raise SourceConfigError(
                f"teensy {self.port!r} rejected CONFIG (channels {tp.channels_of(mask)}, "
                f"sample_rate={self.requested_rate:g}): {reply.reason}")
        return tp.parse_config_result(reply.body)

    # ---- commands -----------------------------------------------------------------------------------
    def _command(self, command: int, payload: bytes = b"", timeout: float = COMMAND_TIMEOUT_S,
                 check: bool = True) -> tp.Reply:
        """Send a command and wait for its reply, decoding (and queueing) data frames meanwhile."""
        name = tp.COMMAND_NAMES.get(command, hex(command))
        with self._port():
            link = self._link
            if link is None:
                raise self._loss_error() if self._lost else SourceConnectionError(f"teensy {self.port!r} is not open")
            try:
                token = link.send(command, payload)
                self._expected[token] = command
                try:
                    self._await_reply(link, token, name, timeout)
                finally:
                    self._expected.pop(token, None)
            except _LinkGone as exc:
                raise self._mark_lost(exc.cause) from exc.cause
            reply = self._replies.pop(token)
        if check and not reply.ok:
            raise SourceConfigError(f"teensy {self.port!r} refused {name}: {reply.reason}")
        return reply

    def _await_reply(self, link: _Link, token: int, name: str, timeout: float) -> None:
        stats = link.decoder.stats
        foreign, frames, received = stats.foreign_frames, stats.frames, stats.bytes
        deadline = time.monotonic() + timeout
        while token not in self._replies:
            if stats.foreign_frames > foreign:
                raise self._version_error(stats.foreign_version)
            if time.monotonic() > deadline:
                self._unresponsive = True
                raise self._no_reply_error(name, timeout, stats.frames - frames, stats.bytes - received)
            self._handle(link.read(self.poll_interval_s))

    def _no_reply_error(self, name: str, timeout: float, frames: int, received: int) -> SourceConnectionError:
        """Silence, another device's bytes, or a lost reply: three causes, three messages."""
        where = f"teensy {self.port!r}: no answer to {name} within {timeout:g} s"
        if frames:
            return SourceConnectionError(
                f"{where} although {frames} frames arrived: the reply was lost on the link or the firmware is "
                "overloaded; disconnect and connect again")
        if received:
            return SourceConnectionError(
                f"{where}: {received} bytes arrived, none of them a protocol frame: another device is on this "
                "port (a Teensy with other firmware, a different board?); flash firmware/teensy41_ads8688 or "
                "pick the right port (`spectrobot-find` lists the ports that answer)")
        return SourceConnectionError(
            f"{where}: the port is open but the device sends nothing; is it a Teensy running "
            "firmware/teensy41_ads8688 (`spectrobot-find` lists the ports that answer)?")

    def _version_error(self, version: int | None) -> SourceConnectionError:
        return SourceConnectionError(
            f"teensy {self.port!r} speaks protocol version {version}, this host speaks version "
            f"{tp.PROTOCOL_VERSION}: flash firmware/teensy41_ads8688 from this package's version")

    # ---- the byte stream -------------------------------------------------------------------------------
    def _handle(self, frames: list[tp.Frame]) -> None:
        """In stream order: replies to our pending commands are stored by token (any other reply is
        ignored), data frames go through the stream's header check into the queue."""
        if frames:
            self._last_frame = time.monotonic()
            self._unresponsive = False
        for frame in frames:
            if frame.msg_type == tp.DATA:
                if self._stream is None:
                    self._counts["stale_frames"] += 1  # not from a stream we started (an earlier session)
                else:
                    self._queue(self._stream.feed(frame))
            elif frame.msg_type == tp.REPLY | self._expected.get(frame.counter, -1):
                reply = frame.reply()
                self._replies[frame.counter] = reply
                self._on_reply(reply)

    def _on_reply(self, reply: tp.Reply) -> None:
        if reply.command == tp.STOP and reply.ok:
            self._end_stream(tp.parse_stop_result(reply.body))
        elif reply.command == tp.START and reply.ok:
            self._end_stream(None)  # only if a STOP reply went missing
            start = tp.parse_start_result(reply.body)
            self._stream = tp.StreamTracker(start.channel_mask, start.scans_per_frame, self._counts)
            self._frame_period = start.scans_per_frame / self.sample_rate

    def _end_stream(self, stop: tp.StopResult | None) -> None:
        """The stream we started is over: the next one continues the host's index line after it."""
        stream, self._stream = self._stream, None
        if stream is not None:
            self._queue(stream.end(stop))
            self._offset += stream.line_end

    def _queue(self, accepted: list[tuple[int, tp.Frame]]) -> None:
        for index, frame in accepted:
            self._blocks.append((self._offset + index, frame.channel_mask, frame.codes()))

    @contextlib.contextmanager
    def _port(self) -> Iterator[None]:
        """The port, for a command or a sequence of them (re-entrant)."""
        with self._turns:
            self._waiting += 1
        try:
            with self._io_lock:
                yield
        finally:
            with self._turns:
                self._waiting -= 1
                self._turns.notify_all()

    def _poll(self) -> None:
        with self._turns:  # commands first: they read (and queue) the data frames meanwhile
            self._turns.wait_for(lambda: not self._waiting, timeout=self.poll_interval_s)
        link = self._link
        readable = link.wait(self.poll_interval_s) if link is not None else False  # outside the lock
        with self._io_lock:
            link = self._link
            if link is None:
                raise self._loss_error() if self._lost else SourceLostError(f"teensy {self.port!r} is not connected")
            try:
                frames = link.read() if readable else []
            except _LinkGone as exc:
                raise self._mark_lost(exc.cause) from exc.cause
            self._handle(frames)
            if not frames and self._stream is not None:
                self._check_frozen()
            blocks = list(self._blocks)
            self._blocks.clear()
            codes = dict(self._channels)
        for first, mask, data in contiguous_runs(blocks):
            for column, ch in enumerate(tp.channels_of(mask)):
                if ch in codes:
                    self._publish(ch, tp.codes_to_volts(data[:, column], codes[ch]), first, first / self.sample_rate,
                                  self.sample_rate)

    def _check_frozen(self) -> None:
        """Streaming and nothing arrives: the port is open but the device froze (or its USB stalled)."""
        quiet = time.monotonic() - self._last_frame  # the START reply counts: it is a frame
        limit = max(FREEZE_TIMEOUT_S, 5 * self._frame_period)
        if quiet > limit:
            self._unresponsive = True
            raise SourceLostError(
                f"teensy {self.port!r}: streaming, but no data for {quiet:.1f} s (a frame is due every "
                f"{self._frame_period * 1e3:.0f} ms): the device froze or its USB link stalled; the port is still "
                "open and streaming goes on if it recovers, else reset the Teensy and reconnect")

    def _mark_lost(self, cause: BaseException) -> SourceLostError:
        """Record the loss and close the vanished port; every later poll reports the loss (a new error each
        time, chained to `cause`) until the camera reconnects."""
        self._close_link()
        self._lost = (f"teensy {self.port!r}: the device stopped answering ({cause}); unplugged? Reconnect the "
                      "camera after plugging it back in", cause)
        return self._loss_error()

    def _loss_error(self) -> SourceLostError:
        """A new error for the loss _mark_lost() recorded (a fresh object per raise: no growing traceback)."""
        assert self._lost is not None
        message, cause = self._lost
        error = SourceLostError(message)
        error.__cause__ = cause
        return error

    # ---- discovery ---------------------------------------------------------------------------------------
    @classmethod
    def probe(cls, port: str, timeout: float = PROBE_TIMEOUT_S) -> tp.Hello | None:
        """The HELLO reply of the device on `port`, or None if nothing there speaks this protocol."""
        try:
            link = _Link(port)
        except SourceSdkMissingError:
            raise  # no pyserial: not "nothing there"
        except SourceConnectionError:
            return None
        try:
            token = link.send(tp.HELLO)
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline:
                for frame in link.read(0.02):
                    if frame.msg_type == tp.REPLY | tp.HELLO and frame.counter == token:
                        reply = frame.reply()
                        return tp.parse_hello(reply.body) if reply.ok else None
        except (_LinkGone, ValueError, struct.error) as exc:  # an odd reply, or a port gone: not ours
            log.debug("teensy probe of %s: %s: %s", port, type(exc).__name__, exc)
        finally:
            link.close()
        return None

    @classmethod
    def candidate_ports(cls) -> list[str]:
        """PJRC (Teensy) USB serial ports plus those in $SPECTROBOT_TEENSY_PORTS. Other ports are never
        written to: a motor bus would not like our HELLO."""
        ports = [p for p in os.environ.get(PORTS_ENV, "").split(",") if p.strip()]
        _serial_module()  # no pyserial: SourceSdkMissingError with the install line, as on every backend
        from serial.tools import list_ports

        ports += [p.device for p in list_ports.comports() if p.vid == PJRC_USB_VID and p.device not in ports]
        return ports

    @classmethod
    def find(cls) -> list[dict[str, Any]]:
        busy = {address for type_, address in open_sources() if type_ == cls.type}
        found = []
        for port in cls.candidate_ports():
            if port in busy:
                continue
            hello = cls.probe(port)
            if hello is None:
                continue
            for ch in range(hello.adc_channels):
                found.append({
                    "id": f"teensy:{port}:AIN{ch}",
                    "name": f"{hello.device_model} {hello.adc_model} AIN{ch} on {port} (firmware {hello.firmware})",
                    "settings": {"type": "teensy", "port": port, "channel": ch}})
        return found


def _fewer_channels(limit: float, rate: float) -> str:
    most = int(limit // rate)
    return f"use at most {most} channels or a lower sample_rate" if most else "use a lower sample_rate"
