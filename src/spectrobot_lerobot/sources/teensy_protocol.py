"""The Teensy 4.1 + ADS8688 wire protocol, version 1: frames, commands, replies, a resyncing decoder and
the check of each data frame's header against its stream.

Pure Python + numpy, no I/O. The byte layout is specified in `docs/teensy-protocol.md`; the firmware's
portable C (`firmware/teensy41_ads8688/spectrobot_frame.c`) implements the same, and the tests run the
two against each other.

The decoder is written for throughput: it finds sync candidates with `bytes.find`, checks both CRCs in C
(`binascii.crc_hqx` is CRC-16/CCITT with the 0xFFFF start value, `zlib.crc32` the standard CRC-32) and
hands samples out as zero-copy numpy views.
"""

from __future__ import annotations

import binascii
import math
import struct
import zlib
from dataclasses import dataclass, field

import numpy as np

PROTOCOL_VERSION = 1
SYNC = b"\xa5\x5aSB"
HEADER = struct.Struct("<4sBBHIQBBHH")  # sync, version, type, flags, counter, first_index, mask, count, length, crc
HEADER_SIZE = HEADER.size  # 26
TRAILER_SIZE = 4
MAX_PAYLOAD = 4096
ADC_CHANNELS = 8

# message types
DATA = 0x01
HELLO = 0x10
CONFIG = 0x11
START = 0x12
STOP = 0x13
REPLY = 0x80
COMMAND_NAMES = {HELLO: "HELLO", CONFIG: "CONFIG", START: "START", STOP: "STOP"}

# data-frame flags
FLAG_OVERFLOW = 0x0001
FLAG_FIRST = 0x0002

# reply status codes
OK = 0
STATUS_NAMES = {0: "ok", 1: "malformed request", 2: "unknown command", 3: "sample rate out of range",
                4: "aggregate rate exceeded", 5: "invalid range code", 6: "not configured", 7: "busy"}

#: ADS8688 range-select codes -> (span in V, bipolar). LSB = span / 65536.
RANGES: dict[int, tuple[float, bool]] = {
    0x00: (20.48, True),  # +-2.5 x 4.096 V
    0x01: (10.24, True),  # +-1.25 x 4.096 V
    0x02: (5.12, True),  # +-0.625 x 4.096 V
    0x05: (10.24, False),  # 0..2.5 x 4.096 V
    0x06: (5.12, False),  # 0..1.25 x 4.096 V
}
BIPOLAR_RANGES_V = (10.24, 5.12, 2.56)  # the `range` setting: +-range
UNIPOLAR_RANGES_V = (10.24, 5.12)  # the `range` setting: 0..range

CONFIG_PAYLOAD = struct.Struct("<B3x8sI")
HELLO_BODY = struct.Struct("<B3sBBBxIII4x16s16s")
CONFIG_BODY = struct.Struct("<BBHII8s")
START_BODY = struct.Struct("<BBH")
STOP_BODY = struct.Struct("<IIQQ")  # frames_sent, overflow_events, dropped_scans, end_index
STOP_BODY_V010 = struct.Struct("<IIQ")  # firmware 0.1.0: no end_index
COUNTER_MODULO = 1 << 32


def crc16(data: bytes | bytearray | memoryview) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor)."""
    return binascii.crc_hqx(data, 0xFFFF)


def crc32(data: bytes | bytearray | memoryview) -> int:
    """The standard CRC-32 (zlib, Ethernet)."""
    return zlib.crc32(data)


def range_code(range_v: float, unipolar: bool) -> int | None:
    """The ADS8688 range code for the `range`/`unipolar` settings, or None if the ADC has no such range."""
    for code, (span, bipolar) in RANGES.items():
        full_scale = span / 2 if bipolar else span
        if bipolar != bool(unipolar) and math.isclose(full_scale, float(range_v), rel_tol=1e-6):
            return code
    return None


def codes_to_volts(codes: np.ndarray, code: int) -> np.ndarray:
    """Raw straight-binary ADC codes -> volts: bipolar (c - 32768) * LSB, unipolar c * LSB."""
    span, bipolar = RANGES[code]
    lsb = span / 65536.0
    out = codes.astype(np.float64)
    if bipolar:
        out -= 32768.0
    out *= lsb
    return out


def channels_of(mask: int) -> list[int]:
    """Channel numbers in a mask, in the order the payload interleaves them (ascending)."""
    return [ch for ch in range(ADC_CHANNELS) if mask >> ch & 1]


# ---- encoding (the host's commands; the tests' and benchmark's device side) ----------------------
def encode_frame(msg_type: int, payload: bytes = b"", counter: int = 0, first_index: int = 0,
                 channel_mask: int = 0, channel_count: int = 0, flags: int = 0,
                 version: int = PROTOCOL_VERSION) -> bytes:
    if len(payload) > MAX_PAYLOAD:
        raise ValueError(f"payload of {len(payload)} bytes exceeds {MAX_PAYLOAD}")
    head = HEADER.pack(SYNC, version, msg_type, flags, counter & 0xFFFFFFFF, first_index, channel_mask,
                       channel_count, len(payload), 0)[:-2]
    return head + struct.pack("<H", crc16(head)) + payload + struct.pack("<I", crc32(payload))


def encode_data(codes: np.ndarray, channel_mask: int, first_index: int, counter: int, flags: int = 0) -> bytes:
    """A data frame from codes shaped (scans, channels), channels in ascending order."""
    codes = np.ascontiguousarray(codes, dtype="<u2")
    count = len(channels_of(channel_mask))
    if codes.ndim != 2 or codes.shape[1] != count:
        raise ValueError(f"codes must be shaped (scans, {count}) for mask {channel_mask:#04x}")
    return encode_frame(DATA, codes.tobytes(), counter, first_index, channel_mask, count, flags)


def pack_config(channel_mask: int, range_codes: dict[int, int], rate_hz: float) -> bytes:
    codes = bytes(range_codes.get(ch, 0) for ch in range(ADC_CHANNELS))
    return CONFIG_PAYLOAD.pack(channel_mask, codes, round(rate_hz * 1000))


# ---- replies ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Reply:
    command: int
    token: int
    status: int
    body: bytes

    @property
    def ok(self) -> bool:
        return self.status == OK

    @property
    def reason(self) -> str:
        """The device's explanation of a refused command."""
        text = self.body.decode("utf-8", "replace") if not self.ok else ""
        return text or STATUS_NAMES.get(self.status, f"status {self.status}")


@dataclass(frozen=True)
class Hello:
    protocol_version: int
    firmware: str
    adc_channels: int
    adc_bits: int
    streaming: bool
    max_aggregate_rate: int
    timer_clock_hz: int
    serial: int
    device_model: str
    adc_model: str


@dataclass(frozen=True)
class ConfigResult:
    channel_mask: int
    channel_count: int
    scans_per_frame: int
    timer_clock_hz: int
    period_ticks: int
    range_codes: bytes

    @property
    def sample_rate(self) -> float:
        """The exact achieved scan rate."""
        return self.timer_clock_hz / self.period_ticks


@dataclass(frozen=True)
class StartResult:
    channel_mask: int
    channel_count: int
    scans_per_frame: int


@dataclass(frozen=True)
class StopResult:
    """The counters of the stream a STOP ended (or of the last one, when the device was idle)."""

    frames_sent: int
    overflow_events: int
    dropped_scans: int
    end_index: int | None  # first_index + scans of the stream's last frame sent; None from firmware 0.1.0


def _text(raw: bytes) -> str:
    return raw.split(b"\0", 1)[0].decode("ascii", "replace")


def parse_hello(body: bytes) -> Hello:
    (version, fw, channels, bits, state, max_rate, clock, serial, device, adc) = HELLO_BODY.unpack_from(body)
    return Hello(version, ".".join(str(b) for b in fw), channels, bits, bool(state), max_rate, clock, serial,
                 _text(device), _text(adc))


def parse_config_result(body: bytes) -> ConfigResult:
    return ConfigResult(*CONFIG_BODY.unpack_from(body))


def parse_start_result(body: bytes) -> StartResult:
    return StartResult(*START_BODY.unpack_from(body))


def parse_stop_result(body: bytes) -> StopResult:
    """Bodies only grow (later fields appended): read what this host knows, accept the older 16 bytes."""
    if len(body) >= STOP_BODY.size:
        return StopResult(*STOP_BODY.unpack_from(body))
    return StopResult(*STOP_BODY_V010.unpack_from(body), None)


# ---- decoding ---------------------------------------------------------------------------------------
@dataclass(slots=True)
class Frame:
    msg_type: int
    flags: int
    counter: int
    first_index: int
    channel_mask: int
    channel_count: int
    payload: memoryview

    @property
    def scans(self) -> int:
        return len(self.payload) // (2 * self.channel_count) if self.channel_count else 0

    def codes(self) -> np.ndarray:
        """Data-frame samples shaped (scans, channels), uint16, a view of the received bytes."""
        return np.frombuffer(self.payload, dtype="<u2").reshape(-1, self.channel_count)

    def reply(self) -> Reply:
        body = bytes(self.payload)
        return Reply(self.msg_type & ~REPLY, self.counter, body[0] if body else 1, body[1:])


@dataclass
class DecoderStats:
    frames: int = 0
    bytes: int = 0
    crc_errors: int = 0
    resyncs: int = 0
    skipped_bytes: int = 0
    foreign_frames: int = 0
    foreign_version: int | None = None

    def as_dict(self) -> dict[str, int | None]:
        return {"frames": self.frames, "bytes": self.bytes, "crc_errors": self.crc_errors,
                "resyncs": self.resyncs, "skipped_bytes": self.skipped_bytes,
                "foreign_frames": self.foreign_frames, "foreign_version": self.foreign_version}


@dataclass
class FrameDecoder:
    """Turns a byte stream into frames. Any byte that is not part of a valid frame is skipped; after a
    rejected candidate the search restarts at the next byte, so a corrupt length never hides a frame."""

    stats: DecoderStats = field(default_factory=DecoderStats)
    _tail: bytes = b""
    _in_junk: bool = False

    def feed(self, data: bytes | bytearray) -> list[Frame]:
        self.stats.bytes += len(data)
        buf = self._tail + bytes(data) if self._tail else bytes(data)
        frames: list[Frame] = []
        pos = self._scan(buf, frames)
        self._tail = buf[pos:]
        return frames

    def _skip(self, count: int) -> None:
        if count <= 0:
            return
        self.stats.skipped_bytes += count
        if not self._in_junk:
            self.stats.resyncs += 1
            self._in_junk = True

    def _scan(self, buf: bytes, frames: list[Frame]) -> int:
        """Appends the complete frames in buf; returns where the undecided rest begins."""
        view = memoryview(buf)
        n = len(buf)
        pos = 0
        while True:
            i = buf.find(SYNC, pos)
            if i < 0:
                keep = max(pos, n - (len(SYNC) - 1))  # the end may hold the start of a sync word
                self._skip(keep - pos)
                return keep
            self._skip(i - pos)
            if n - i < HEADER_SIZE:
                return i
            frame_len = self._check_header(buf, i)
            if frame_len == 0:
                self._reject(i)
                pos = i + 1
                continue
            if n - i < frame_len:
                if not self._complete_frame_after(buf, i):
                    return i
                self.stats.crc_errors += 1  # cut short: a whole valid frame starts inside it
                self._reject(i)
                pos = i + 1
                continue
            end = i + frame_len
            payload = view[i + HEADER_SIZE:end - TRAILER_SIZE]
            if zlib.crc32(payload) != int.from_bytes(buf[end - TRAILER_SIZE:end], "little"):
                self.stats.crc_errors += 1
                self._reject(i)
                pos = i + 1
                continue
            _, _, msg_type, flags, counter, first, mask, count, _, _ = HEADER.unpack_from(buf, i)
            frames.append(Frame(msg_type, flags, counter, first, mask, count, payload))
            self.stats.frames += 1
            self._in_junk = False
            pos = end

    def _reject(self, i: int) -> None:
        """The candidate at i is no frame: a new resync starts with its first byte."""
        self._in_junk = False
        self._skip(1)

    def _check_header(self, buf: bytes, i: int) -> int:
        """The frame's total length if the header at i is a valid v1 header, else 0 (and counted)."""
        length, problem, version = _header_at(buf, i)
        if problem == "crc":
            self.stats.crc_errors += 1
        elif problem == "version":
            self.stats.foreign_frames += 1
            self.stats.foreign_version = version
        return 0 if problem else length

    @staticmethod
    def _complete_frame_after(buf: bytes, i: int) -> bool:
        """Whether a whole valid frame starts after i within buf: then the incomplete frame at i lost
        bytes and waiting for the rest would only hold back good frames (a reply most of all)."""
        j = buf.find(SYNC, i + 1)
        while j >= 0 and len(buf) - j >= HEADER_SIZE:
            length, problem, _ = _header_at(buf, j)
            end = j + length
            if not problem and end <= len(buf) and \
                    zlib.crc32(buf[j + HEADER_SIZE:end - TRAILER_SIZE]) == int.from_bytes(buf[end - 4:end], "little"):
                return True
            j = buf.find(SYNC, j + 1)
        return False


def _header_at(buf: bytes, i: int) -> tuple[int, str, int]:
    """(total frame length, problem, version) of the header at i; problem is '' for a valid v1 header,
    else 'crc', 'version' or 'shape'."""
    (_, version, msg_type, _, _, _, mask, count, length, crc) = HEADER.unpack_from(buf, i)
    if binascii.crc_hqx(buf[i:i + HEADER_SIZE - 2], 0xFFFF) != crc:
        return 0, "crc", version
    if version != PROTOCOL_VERSION:
        return 0, "version", version
    if length > MAX_PAYLOAD or (msg_type == DATA and not _data_shape_ok(mask, count, length)):
        return 0, "shape", version
    return HEADER_SIZE + length + TRAILER_SIZE, "", version


def _data_shape_ok(mask: int, count: int, length: int) -> bool:
    return count >= 1 and mask.bit_count() == count and length > 0 and length % (2 * count) == 0


# ---- the stream: which data frames to use ----------------------------------------------------------
class StreamTracker:
    """One device stream (START to STOP) as an index line: checks each data frame's header against the
    stream (protocol section 3.1) and says which frames to use, at which line index, and what was lost.

    `counter` and `first_index` advance together, so a header that passed its CRC-16 but claims another
    index (about one corrupted header in 65 536, or a firmware bug) is told from a real jump: a frame
    that does not continue the stream is held until the next frame confirms it (an overflow) or shows it
    forged (discarded and counted). One forged frame therefore costs that frame, never the session.

    `counts` is the connection's counter dict (shared by its streams): lost_samples, dropped_frames,
    rejected_frames, device_overflows, index_resets.
    """

    def __init__(self, channel_mask: int, scans_per_frame: int, counts: dict[str, int]) -> None:
        self.mask = channel_mask
        self.scans_per_frame = scans_per_frame
        self.counts = counts
        self.next_index = 0  # device index after the last accepted frame
        self.next_counter = 0
        self.base = 0  # line index = base + device index (moves only if the device restarts its count)
        self.held: Frame | None = None

    @property
    def line_end(self) -> int:
        """The line index after the last scan of the stream known so far."""
        return self.base + self.next_index

    def _jump(self, frame: Frame, index: int, counter: int) -> int | None:
        """How far `frame` lies past a line expecting (index, counter), in scans, once the frames lost on
        the link (counter steps) are accounted for: 0 continues the line, > 0 is an overflow's size."""
        frames = (frame.counter - counter) % COUNTER_MODULO
        return frame.first_index - index - frames * self.scans_per_frame if frames < COUNTER_MODULO // 2 else None

    def _fits(self, frame: Frame, index: int, counter: int) -> bool:
        return self._jump(frame, index, counter) == 0

    def _confirms(self, frame: Frame, held: Frame) -> bool:
        """Whether `frame` continues the held frame's line: directly, or after a further overflow (sustained
        overload flags frame after frame, each a jump of whole frames; the flag may be on a frame lost on
        the link, then the counter shows that loss)."""
        counter = (held.counter + 1) % COUNTER_MODULO
        jump = self._jump(frame, held.first_index + self.scans_per_frame, counter)
        if jump is None or jump < 0 or jump % self.scans_per_frame:
            return False
        return jump == 0 or bool(frame.flags & FLAG_OVERFLOW) or frame.counter != counter

    def feed(self, frame: Frame) -> list[tuple[int, Frame]]:
        """(line index, frame) of the frames to use now, in stream order."""
        if frame.channel_mask != self.mask or frame.scans != self.scans_per_frame:
            self.counts["rejected_frames"] += 1  # not this stream's shape: its scans show up as lost
            return []
        held, self.held = self.held, None
        accepted = []
        if held is not None and self._confirms(frame, held):
            if held.first_index < self.next_index:  # confirmed, but behind us: the device restarted its count
                self.counts["index_resets"] += 1
                self.base += self.next_index - held.first_index
                self.next_index, self.next_counter = held.first_index, held.counter
            accepted.append(self._accept(held))
        elif held is not None:
            self.counts["rejected_frames"] += 1  # the held frame was not confirmed: its header lied
        if self._fits(frame, self.next_index, self.next_counter):
            accepted.append(self._accept(frame))
        else:
            self.held = frame  # a jump: an overflow, or a forged header; the next frame decides
        return accepted

    def end(self, stop: StopResult | None) -> list[tuple[int, Frame]]:
        """The STOP reply closes the stream: its end_index and frames_sent decide a held frame and count the
        frames lost just before the STOP. Without them (firmware 0.1.0, or no reply) a held frame cannot be
        confirmed and is discarded."""
        held, self.held = self.held, None
        end_index = stop.end_index if stop is not None else None
        accepted = []
        if held is not None:
            if end_index is not None and held.first_index >= self.next_index and self._ends_at(held, stop):
                accepted.append(self._accept(held))
            else:
                self.counts["rejected_frames"] += 1
        if end_index is not None and end_index > self.next_index:
            self.counts["lost_samples"] += end_index - self.next_index
            self.next_index = end_index
        return accepted

    def _ends_at(self, held: Frame, stop: StopResult) -> bool:
        """Whether the stream can end at `stop` after `held`: the frames sent after it (by the counter)
        fill the rest exactly, or with overflows between them (whole frames more); none after it: exact."""
        after = (stop.frames_sent - 1 - held.counter) % COUNTER_MODULO
        rest = (stop.end_index or 0) - held.first_index - self.scans_per_frame
        if after >= COUNTER_MODULO // 2:
            return False
        if after == 0:
            return rest == 0
        return rest >= after * self.scans_per_frame and rest % self.scans_per_frame == 0

    def _accept(self, frame: Frame) -> tuple[int, Frame]:
        self.counts["lost_samples"] += frame.first_index - self.next_index
        self.counts["dropped_frames"] += (frame.counter - self.next_counter) % COUNTER_MODULO
        if frame.flags & FLAG_OVERFLOW:
            self.counts["device_overflows"] += 1
        self.next_index = frame.first_index + self.scans_per_frame
        self.next_counter = (frame.counter + 1) % COUNTER_MODULO
        return self.base + frame.first_index, frame
