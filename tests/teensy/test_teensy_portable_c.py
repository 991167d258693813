"""The firmware's portable C, loaded from the host build, agrees byte for byte with the Python side."""

from __future__ import annotations

import ctypes
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
from system_parts import ARM_GCC, require_program
from teensy_fakes import C_SOURCES, FIRMWARE, TEST_RING_SLOTS

from spectrobot_lerobot.sources import teensy_protocol as tp

pytestmark = pytest.mark.timeout(60)

CHECK = b"123456789"


class SbHeader(ctypes.Structure):
    _fields_ = [("version", ctypes.c_uint8), ("type", ctypes.c_uint8), ("flags", ctypes.c_uint16),
                ("counter", ctypes.c_uint32), ("first_index", ctypes.c_uint64), ("channel_mask", ctypes.c_uint8),
                ("channel_count", ctypes.c_uint8), ("payload_length", ctypes.c_uint16)]


@pytest.fixture(scope="module")
def lib(c_build: dict[str, Path]) -> ctypes.CDLL:
    lib = ctypes.CDLL(str(c_build["lib"]))
    lib.sb_crc16.restype = ctypes.c_uint16
    lib.sb_crc32_update.restype = ctypes.c_uint32
    lib.sb_crc32_update.argtypes = [ctypes.c_uint32, ctypes.c_char_p, ctypes.c_size_t]
    lib.sb_encode_frame.restype = ctypes.c_size_t
    lib.sb_encode_reply.restype = ctypes.c_size_t
    lib.sb_encode_reply.argtypes = [ctypes.c_char_p, ctypes.c_size_t, ctypes.c_uint8, ctypes.c_uint32,
                                    ctypes.c_uint8, ctypes.c_char_p, ctypes.c_size_t, ctypes.c_char_p]
    lib.sb_parser_push.argtypes = [ctypes.c_void_p, ctypes.c_uint8]
    return lib


def test_crc_check_values(lib: ctypes.CDLL):
    assert lib.sb_crc16(CHECK, len(CHECK)) == tp.crc16(CHECK) == 0x29B1
    assert lib.sb_crc32_update(0, CHECK, len(CHECK)) == tp.crc32(CHECK) == 0xCBF43926
    whole = lib.sb_crc32_update(0, CHECK, 9)
    assert lib.sb_crc32_update(lib.sb_crc32_update(0, CHECK[:4], 4), CHECK[4:], 5) == whole
    assert lib.sb_crc32_update(0, b"", 0) == 0


def test_c_frames_equal_python_frames(lib: ctypes.CDLL):
    rng = np.random.default_rng(1)
    for mask in (0x01, 0x22, 0xFF):
        codes = rng.integers(0, 65536, (37, bin(mask).count("1")), dtype=np.uint16)
        payload = codes.astype("<u2").tobytes()
        header = SbHeader(1, tp.DATA, tp.FLAG_OVERFLOW, 7, 123_456_789_012, mask, codes.shape[1], len(payload))
        out = ctypes.create_string_buffer(tp.HEADER_SIZE + len(payload) + tp.TRAILER_SIZE)
        n = lib.sb_encode_frame(out, len(out), ctypes.byref(header), payload)
        frame = tp.encode_data(codes, mask, 123_456_789_012, 7, tp.FLAG_OVERFLOW)
        assert out.raw[:n] == frame
        (decoded,) = tp.FrameDecoder().feed(frame)
        np.testing.assert_array_equal(decoded.codes(), codes)


def test_c_replies_decode_in_python(lib: ctypes.CDLL):
    out = ctypes.create_string_buffer(256)
    body = tp.START_BODY.pack(0x22, 2, 40)
    n = lib.sb_encode_reply(out, 256, tp.START, 99, 0, body, len(body), None)
    (frame,) = tp.FrameDecoder().feed(out.raw[:n])
    reply = frame.reply()
    assert (reply.command, reply.token, reply.ok, reply.body) == (tp.START, 99, True, body)
    n = lib.sb_encode_reply(out, 256, tp.CONFIG, 5, 4, None, 0, b"too fast")
    (frame,) = tp.FrameDecoder().feed(out.raw[:n])
    assert (frame.reply().status, frame.reply().reason) == (4, "too fast")


def test_c_parser_resyncs_on_python_commands(lib: ctypes.CDLL):
    parser = ctypes.create_string_buffer(512)  # larger than sb_parser
    lib.sb_parser_init(parser)
    good = tp.encode_frame(tp.CONFIG, tp.pack_config(0x03, {0: 0, 1: 5}, 20_000), counter=41)
    broken = bytearray(good)
    broken[30] ^= 0xFF  # payload CRC fails: the parser must restart one byte later
    stream = b"\x00\xa5\x5aS" + bytes(broken) + b"junk\xa5" + good + good[:10]
    complete = [i for i, byte in enumerate(stream) if lib.sb_parser_push(parser, byte)]
    assert complete == [len(stream) - 11]
    # a command cut short, then two good ones: the first good one completes the cut one's claimed length
    hello = tp.encode_frame(tp.HELLO, counter=42)
    lib.sb_parser_init(parser)
    stream = good[:-8] + hello + hello
    complete = [i for i, byte in enumerate(stream) if lib.sb_parser_push(parser, byte)]
    assert len(complete) == 2 and complete[-1] == len(stream) - 1


def test_the_ring_discards_whole_frames_and_flags_the_next(lib: ctypes.CDLL):
    lib.sb_ring_peek.restype = ctypes.c_void_p
    ring = ctypes.create_string_buffer(TEST_RING_SLOTS * 1100 + 256)
    lib.sb_ring_reset(ring, 1, 4)
    for scan in range(4 * (TEST_RING_SLOTS + 5)):  # 5 frames more than the ring holds
        lib.sb_ring_push_scan(ring, (ctypes.c_uint16 * 1)(scan & 0xFFFF))
    firsts = []
    while (slot := lib.sb_ring_peek(ring)) is not None:
        firsts.append(ctypes.c_uint64.from_address(slot).value)
        lib.sb_ring_pop(ring)
    assert firsts == [4 * k for k in range(TEST_RING_SLOTS - 1)]  # one slot stays free for the interrupt
    lib.sb_ring_push_scan(ring, (ctypes.c_uint16 * 1)(0))
    for _ in range(3):
        lib.sb_ring_push_scan(ring, (ctypes.c_uint16 * 1)(0))
    slot = lib.sb_ring_peek(ring)
    flags = ctypes.c_uint16.from_address(slot + 8).value
    assert ctypes.c_uint64.from_address(slot).value == 4 * (TEST_RING_SLOTS + 5)
    assert flags & tp.FLAG_OVERFLOW


def test_portable_c_builds_for_cortex_m7(tmp_path: Path):
    gcc = require_program(ARM_GCC[0], "the ARM compiler for the Cortex-M7 build check", ARM_GCC[1])
    flags = ["-mcpu=cortex-m7", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv5-d16", "-ffreestanding", "-std=c99",
             "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic"]
    for source in C_SOURCES:
        obj = tmp_path / (source.stem + ".o")
        subprocess.run([gcc, *flags, "-I", str(FIRMWARE), "-c", str(source), "-o", str(obj)], check=True)
        assert obj.stat().st_size > 0
    assert os.access(tmp_path, os.R_OK)


# ---- the device's command rules (protocol section 2.1), as the firmware runs them ------------------
class SbConfigResult(ctypes.Structure):
    _fields_ = [("channel_mask", ctypes.c_uint8), ("channel_count", ctypes.c_uint8),
                ("scans_per_frame", ctypes.c_uint16), ("timer_clock_hz", ctypes.c_uint32),
                ("period_ticks", ctypes.c_uint32), ("range_codes", ctypes.c_uint8 * 8)]


class SbDevice(ctypes.Structure):
    _fields_ = [("timer_clock_hz", ctypes.c_uint32), ("max_aggregate_rate", ctypes.c_uint32),
                ("config", SbConfigResult), ("configured", ctypes.c_uint8), ("streaming", ctypes.c_uint8)]


class SbDecision(ctypes.Structure):
    _fields_ = [("command", ctypes.c_uint8), ("token", ctypes.c_uint32), ("status", ctypes.c_uint8),
                ("reason", ctypes.c_char_p), ("action", ctypes.c_uint8), ("result", SbConfigResult)]


class SbIdentity(ctypes.Structure):
    _fields_ = [("firmware", ctypes.c_uint8 * 3), ("streaming", ctypes.c_uint8),
                ("max_aggregate_rate", ctypes.c_uint32), ("timer_clock_hz", ctypes.c_uint32),
                ("serial", ctypes.c_uint32), ("device_model", ctypes.c_char_p), ("adc_model", ctypes.c_char_p)]


NOTHING, CONFIGURE, START, STOP = range(4)  # enum sb_action


class Device:
    """The portable command rules with a ring, driven command by command; replies decoded in Python."""

    def __init__(self, lib: ctypes.CDLL, clock: int = 24_000_000, max_rate: int = 500_000) -> None:
        self.lib = lib
        lib.sb_device_reply.restype = ctypes.c_size_t
        lib.sb_ring_peek.restype = ctypes.c_void_p
        self.state = SbDevice()
        lib.sb_device_init(ctypes.byref(self.state), clock, max_rate)
        self.ring = ctypes.create_string_buffer(TEST_RING_SLOTS * 1100 + 256)
        lib.sb_ring_reset(self.ring, 0, 0)
        self.identity = SbIdentity((0, 2, 0), 0, max_rate, clock, 1, b"Teensy 4.1", b"ADS8688")
        self.token = 100

    def command(self, kind: int, payload: bytes = b"") -> tuple[tp.Reply, int]:
        self.token += 1
        header = SbHeader(1, kind, 0, self.token, 0, 0, 0, len(payload))
        decision = SbDecision()
        self.lib.sb_device_decide(ctypes.byref(self.state), ctypes.byref(header), payload, ctypes.byref(decision))
        if decision.action == START:
            self.lib.sb_ring_reset(self.ring, self.state.config.channel_count, self.state.config.scans_per_frame)
        out = ctypes.create_string_buffer(256)
        n = self.lib.sb_device_reply(ctypes.byref(self.state), ctypes.byref(decision), ctypes.byref(self.identity),
                                     self.ring, out, 256)
        (frame,) = tp.FrameDecoder().feed(out.raw[:n])
        reply = frame.reply()
        assert (reply.command, reply.token, frame.msg_type) == (kind, self.token, tp.REPLY | kind)
        return reply, decision.action

    def config(self, mask: int, rate_hz: float = 20_000.0, codes: dict[int, int] | None = None):
        return self.command(tp.CONFIG, tp.pack_config(mask, codes or {}, rate_hz))

    def stream(self, scans: int, sent: int) -> None:
        """The interrupt pushes `scans` scans, the main loop sends `sent` frames."""
        count = self.state.config.channel_count
        for i in range(scans):
            self.lib.sb_ring_push_scan(self.ring, (ctypes.c_uint16 * count)(*([i & 0xFFFF] * count)))
        for _ in range(sent):
            assert self.lib.sb_ring_peek(self.ring) is not None
            self.lib.sb_ring_pop(self.ring)


def test_the_command_rules_idle_and_streaming(lib: ctypes.CDLL):
    dev = Device(lib)
    reply, _ = dev.command(tp.STOP)  # idle since power-up: OK, all counters 0
    assert reply.ok and tp.parse_stop_result(reply.body) == tp.StopResult(0, 0, 0, 0)
    assert dev.command(tp.START)[0].status == 6  # nothing configured
    reply, action = dev.config(0)  # a rate query: answers, stores nothing
    result = tp.parse_config_result(reply.body)
    assert (reply.ok, action, result.channel_count, result.scans_per_frame, result.period_ticks) == \
        (True, NOTHING, 0, 0, 1200)
    assert dev.command(tp.START)[0].status == 6
    reply, action = dev.config(0x03, codes={0: 0x00, 1: 0x06})
    assert (reply.ok, action, tp.parse_config_result(reply.body).scans_per_frame) == (True, CONFIGURE, 40)
    reply, action = dev.config(0x01, codes={0: 0x03})  # invalid range code: refused, the stored one kept
    assert (reply.status, action) == (5, NOTHING)
    reply, action = dev.command(tp.START)
    assert (reply.ok, action, tp.parse_start_result(reply.body)) == (True, START, tp.StartResult(0x03, 2, 40))
    dev.stream(scans=3 * 40 + 10, sent=2)  # 3 frames committed, 2 sent, a partial one filling
    hello = tp.parse_hello(dev.command(tp.HELLO)[0].body)
    assert hello.streaming and hello.firmware == "0.2.0"
    reply, action = dev.config(0)  # a rate query while streaming: the stream goes on
    assert (reply.ok, action, dev.state.streaming) == (True, NOTHING, 1)
    assert dev.config(0x01)[0].status == 7 and dev.state.streaming  # busy: STOP first
    assert dev.command(tp.START)[0].status == 7 and dev.state.streaming  # busy: the stream goes on
    assert dev.command(0x20)[0].status == 2 and dev.state.streaming
    reply, action = dev.command(tp.STOP)  # the unsent frame and the partial one are discarded
    stop = tp.parse_stop_result(reply.body)
    assert (reply.ok, action, stop) == (True, STOP, tp.StopResult(2, 0, 0, 80))
    reply, action = dev.command(tp.STOP)  # idle: repeats the last stream's counters
    assert (action, tp.parse_stop_result(reply.body)) == (NOTHING, stop)
    assert not tp.parse_hello(dev.command(tp.HELLO)[0].body).streaming


def test_a_stop_body_of_firmware_0_1_0_is_accepted_without_an_end_index():
    assert tp.parse_stop_result(tp.STOP_BODY_V010.pack(5, 1, 80)) == tp.StopResult(5, 1, 80, None)


def reference_ticks(clock: int, rate_mhz: int) -> int:
    """The document's rule, as a device maker would write it: nearest integer, halves up."""
    return (clock * 2000 // rate_mhz + 1) // 2


@pytest.mark.parametrize(("clock", "max_rate", "mask", "rate_mhz", "status", "ticks", "spf"), [
    (24_000_000, 500_000, 0x01, 20_000_000, 0, 1200, 40),  # 20 kS/s exact
    (24_000_000, 500_000, 0xFF, 62_500_000, 0, 384, 64),  # the full aggregate rate, 8 channels
    (24_000_000, 500_000, 0x01, 200_000_000, 0, 120, 400),  # 2 ms of scans: 400 <= 512
    (24_000_000, 500_000, 0x03, 400_000_000, 4, None, None),  # 2 x 400 kS/s
    (24_000_000, 499_999, 0xFF, 62_499_000, 4, None, None),  # requested fits, achieved 62 500 does not
    (24_000_000, 500_000, 0x00, 400_000_000, 0, 60, 0),  # a rate query skips the aggregate check
    (1_000, 500_000, 0x01, 400_000, 0, 3, 1),  # 2.5 ticks: halves round up
    (1_000, 500_000, 0x01, 300_000, 0, 3, 1),  # 3.33 ticks round down (333.3 S/s achieved)
    (24_000_000, 500_000, 0x01, 0, 3, None, None),  # rate 0
    (24_000_000, 500_000, 0x01, 1, 3, None, None),  # 1 mHz: 2.4e10 ticks do not fit 32 bits
    (1_000, 500_000, 0x01, 20_000_000, 3, None, None),  # 0.05 ticks round to 0
    (24_000_000, 500_000, 0x80, 1_000, 0, 24_000_000, 1),  # 1 S/s: one scan per frame at least
])
def test_rate_rounding_and_checks_follow_the_document(lib, clock, max_rate, mask, rate_mhz, status, ticks, spf):
    dev = Device(lib, clock, max_rate)
    channels = tp.channels_of(mask)
    reply, _ = dev.command(tp.CONFIG, tp.CONFIG_PAYLOAD.pack(mask, bytes(8), rate_mhz))
    assert reply.status == status, reply.reason
    if status == 0:
        result = tp.parse_config_result(reply.body)
        assert result.period_ticks == ticks == reference_ticks(clock, rate_mhz)
        assert result.scans_per_frame == spf
        expected_spf = min(max(clock // (ticks * 500), 1), 512 // len(channels)) if channels else 0
        assert result.scans_per_frame == expected_spf
