"""Property-based fuzz of the frame decoder: garbage never crashes it, never invents a sample, never
hides the valid frame that follows it."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from spectrobot_lerobot.sources import teensy_protocol as tp

pytestmark = pytest.mark.timeout(120)
FUZZ = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@st.composite
def data_frames(draw: st.DrawFn) -> tuple[bytes, tuple[int, bytes]]:
    mask = draw(st.integers(1, 255))
    count = bin(mask).count("1")
    scans = draw(st.integers(1, 512 // count))
    first = draw(st.integers(0, 2**40))
    seed = draw(st.integers(0, 2**32 - 1))
    codes = np.random.default_rng(seed).integers(0, 65536, (scans, count), dtype=np.uint16)
    frame = tp.encode_data(codes, mask, first, draw(st.integers(0, 2**32 - 1)))
    return frame, (first, codes.tobytes())


def chunked(stream: bytes, cuts: list[int]) -> list[bytes]:
    points = sorted({c % (len(stream) + 1) for c in cuts})
    return [stream[a:b] for a, b in zip([0, *points], [*points, len(stream)], strict=True)]


def decode(chunks: list[bytes]) -> tuple[list[tp.Frame], tp.FrameDecoder]:
    decoder = tp.FrameDecoder()
    frames = [f for chunk in chunks for f in decoder.feed(chunk)]
    return frames, decoder


def sync_soup() -> st.SearchStrategy[bytes]:
    """Garbage rich in sync words and frame fragments, the hard case for a resyncing decoder."""
    piece = st.one_of(st.binary(max_size=40), st.just(tp.SYNC), st.just(tp.SYNC[:3]),
                      data_frames().map(lambda f: f[0][: len(f[0]) // 2]))
    return st.lists(piece, max_size=8).map(b"".join)


@FUZZ
@given(st.binary(max_size=4096), st.lists(st.integers(0, 5000), max_size=6))
def test_arbitrary_bytes_never_crash_and_yield_nothing(junk: bytes, cuts: list[int]):
    frames, decoder = decode(chunked(junk, cuts))
    assert frames == []
    assert decoder.stats.bytes == len(junk)


@FUZZ
@given(sync_soup(), data_frames(), sync_soup(), st.lists(st.integers(0, 10_000), max_size=6))
def test_a_valid_frame_after_garbage_is_recovered(before: bytes, frame, after: bytes, cuts: list[int]):
    raw, (first, payload) = frame
    frames, _ = decode(chunked(before + raw + after, cuts))
    recovered = [(f.first_index, bytes(f.payload)) for f in frames if f.msg_type == tp.DATA]
    assert (first, payload) in recovered


@FUZZ
@given(st.lists(st.tuples(data_frames(), st.booleans(), st.integers(0, 10_000)), min_size=1, max_size=6),
       st.lists(st.integers(0, 40_000), max_size=8), st.binary(max_size=64))
def test_corrupted_streams_yield_only_sent_samples(items, cuts: list[int], junk: bytes):
    stream = bytearray()
    sent, intact = set(), set()
    for (raw, key), corrupt, where in items:
        frame = bytearray(raw)
        if corrupt:
            frame[where % len(frame)] ^= 1 << (where % 8)
        else:
            intact.add(key)
        sent.add(key)
        stream += junk + frame
    frames, _ = decode(chunked(bytes(stream), cuts))
    got = {(f.first_index, bytes(f.payload)) for f in frames}
    assert got <= sent  # nothing invented; a corrupted frame's header can survive only with its payload
    assert intact <= got  # every frame that was sent intact comes out
