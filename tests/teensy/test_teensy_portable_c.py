"""The firmware's portable C, loaded from the host build, agrees byte for byte with the Python side."""

from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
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
    gcc = shutil.which("arm-none-eabi-gcc")
    if gcc is None:
        print("SKIP reason: arm-none-eabi-gcc not installed (Debian: apt-get install --no-install-recommends "
              "gcc-arm-none-eabi); the Cortex-M7 build check did not run")
        pytest.skip("arm-none-eabi-gcc is not installed: Cortex-M7 build check skipped")
    flags = ["-mcpu=cortex-m7", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv5-d16", "-ffreestanding", "-std=c99",
             "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic"]
    for source in C_SOURCES:
        obj = tmp_path / (source.stem + ".o")
        subprocess.run([gcc, *flags, "-I", str(FIRMWARE), "-c", str(source), "-o", str(obj)], check=True)
        assert obj.stat().st_size > 0
    assert os.access(tmp_path, os.R_OK)
