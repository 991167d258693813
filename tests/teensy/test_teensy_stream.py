"""The per-stream header check (protocol section 3.1): a forged header costs one counted frame, never the
session; overflows and link losses are counted exactly; nothing lands at a wrong index."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spectrobot_lerobot.sources import teensy_protocol as tp

SPF, MASK = 40, 0x05
PAYLOAD = memoryview(bytes(SPF * 2 * 2))


def counts() -> dict[str, int]:
    return dict.fromkeys(("lost_samples", "dropped_frames", "rejected_frames", "device_overflows",
                          "index_resets"), 0)


def frame(counter: int, first: int, flags: int = 0, mask: int = MASK, payload: memoryview = PAYLOAD) -> tp.Frame:
    return tp.Frame(tp.DATA, flags, counter, first, mask, mask.bit_count(), payload)


def stop(frames_sent: int, end_index: int | None) -> tp.StopResult:
    return tp.StopResult(frames_sent, 0, 0, end_index)


def run(frames: list[tp.Frame], end: tp.StopResult | None) -> tuple[list[tuple[int, int]], dict[str, int]]:
    """(line index, counter) of the frames used, and the counters."""
    c = counts()
    tracker = tp.StreamTracker(MASK, SPF, c)
    used = [out for f in frames for out in tracker.feed(f)] + tracker.end(end)
    return [(index, f.counter) for index, f in used], c


def genuine(n: int) -> list[tp.Frame]:
    return [frame(k, k * SPF) for k in range(n)]


def test_a_forged_index_costs_one_frame_and_the_next_frame_is_used_at_once():
    frames = genuine(10)
    frames[4] = frame(4, 4 * SPF + 1_000_000)  # passed the CRC-16, counter continuous: the case
    used, c = run(frames[:6], None)
    assert used == [(k * SPF, k) for k in (0, 1, 2, 3, 5)]  # frame 5 decided frame 4 and is used
    assert c == {**counts(), "lost_samples": SPF, "dropped_frames": 1, "rejected_frames": 1}
    used, c = run(frames, stop(10, 10 * SPF))
    assert [k for _, k in used] == [0, 1, 2, 3, 5, 6, 7, 8, 9]
    assert c["lost_samples"] == SPF and c["rejected_frames"] == 1


@pytest.mark.parametrize("forged", [
    frame(4, 3 * SPF),  # index back to the previous frame's
    frame(4, 0),  # index back to the start
    frame(1004, 4 * SPF),  # counter forged, index right
    frame(4, 4 * SPF + 7),  # index off by less than a frame
    frame(4, 4 * SPF, mask=0x07, payload=memoryview(bytes(SPF * 3 * 2))),  # another channel set
    frame(4, 4 * SPF, payload=memoryview(bytes(SPF))),  # shorter than scans_per_frame
])
def test_any_forged_header_costs_exactly_its_frame(forged):
    frames = genuine(8)
    frames[4] = forged
    used, c = run(frames, stop(8, 8 * SPF))
    assert used == [(k * SPF, k) for k in (0, 1, 2, 3, 5, 6, 7)]
    assert (c["lost_samples"], c["rejected_frames"], c["dropped_frames"]) == (SPF, 1, 1)


def test_an_overflow_is_held_one_frame_then_confirmed():
    frames = [*genuine(3), frame(3, 10 * SPF, tp.FLAG_OVERFLOW), frame(4, 11 * SPF)]
    used, c = run(frames, stop(5, 12 * SPF))
    assert used == [(0, 0), (SPF, 1), (2 * SPF, 2), (10 * SPF, 3), (11 * SPF, 4)]
    assert c == {**counts(), "lost_samples": 7 * SPF, "device_overflows": 1}


def test_sustained_overload_flags_frame_after_frame_and_each_is_used():
    frames = [*genuine(2), frame(2, 4 * SPF, tp.FLAG_OVERFLOW), frame(3, 6 * SPF, tp.FLAG_OVERFLOW),
              frame(4, 9 * SPF, tp.FLAG_OVERFLOW), frame(5, 10 * SPF)]
    used, c = run(frames, stop(6, 11 * SPF))
    assert used == [(0, 0), (SPF, 1), (4 * SPF, 2), (6 * SPF, 3), (9 * SPF, 4), (10 * SPF, 5)]
    assert c == {**counts(), "lost_samples": 5 * SPF, "device_overflows": 3}


def test_an_overflow_whose_flagged_frame_was_lost_is_still_counted_exactly():
    frames = [*genuine(3), frame(4, 11 * SPF), frame(5, 12 * SPF)]  # frame 3 (flagged) lost on the link
    used, c = run(frames, stop(6, 13 * SPF))
    assert [k for _, k in used] == [0, 1, 2, 4, 5]
    assert (c["lost_samples"], c["dropped_frames"], c["rejected_frames"]) == (8 * SPF, 1, 0)


def test_the_end_index_counts_frames_lost_just_before_stop_and_decides_a_held_frame():
    used, c = run(genuine(5)[:3], stop(5, 5 * SPF))  # frames 3 and 4 lost, then STOP
    assert len(used) == 3 and c["lost_samples"] == 2 * SPF
    used, c = run([*genuine(3), frame(3, 9 * SPF, tp.FLAG_OVERFLOW)], stop(4, 10 * SPF))  # the overflow is the last
    assert [k for _, k in used] == [0, 1, 2, 3] and c["lost_samples"] == 6 * SPF and c["rejected_frames"] == 0
    used, c = run([*genuine(3), frame(3, 3 * SPF + 1_000_000)], stop(4, 4 * SPF))  # a forged last frame
    assert [k for _, k in used] == [0, 1, 2] and (c["lost_samples"], c["rejected_frames"]) == (SPF, 1)
    used, c = run([*genuine(3), frame(3, 9 * SPF)], stop(4, None))  # firmware 0.1.0: no end index to confirm it
    assert [k for _, k in used] == [0, 1, 2] and c["rejected_frames"] == 1


def test_a_device_that_restarts_its_count_is_followed_not_dropped_for_ever():
    frames = [*genuine(4), *(frame(k, k * SPF) for k in range(3))]  # back to 0 without START (a bug)
    used, c = run(frames, stop(3, 3 * SPF))
    assert used == [(k * SPF, k) for k in range(4)] + [(4 * SPF, 0), (5 * SPF, 1), (6 * SPF, 2)]
    assert (c["index_resets"], c["rejected_frames"], c["lost_samples"]) == (1, 0, 0)


def test_counter_wraps_modulo_2_32():
    start = 2**32 - 2
    frames = [frame((start + k) % 2**32, k * SPF) for k in range(5)]
    c = counts()
    tracker = tp.StreamTracker(MASK, SPF, c)
    tracker.next_counter = start
    used = [out for f in frames for out in tracker.feed(f)]
    assert len(used) == 5 and c["dropped_frames"] == c["rejected_frames"] == 0


def tagged(k: int) -> memoryview:
    """A payload that names its frame, so a test can tell where each used frame really belongs."""
    return memoryview(k.to_bytes(4, "little") + bytes(SPF * 4 - 4))


#: forged first_index deltas the stream can tell: far ahead (beyond any overflow here), or not a whole
#: number of frames. (A forged index that exactly undoes an overflow's jump agrees with the stream and
#: cannot be told from a real frame; the protocol document says so.)
FORGED_DELTAS = st.one_of(st.integers(1000, 25_000).map(lambda m: m * SPF),
                          st.integers(-10**6, 10**6).filter(lambda d: d % SPF != 0))


@st.composite
def streams(draw: st.DrawFn):
    """A genuine stream with overflows and link losses, some received headers forged."""
    n = draw(st.integers(1, 40))
    sent, index = [], 0
    for k in range(n):
        jump = draw(st.sampled_from([0] * 6 + [1, 3])) if k else 0  # frames an overflow discarded before k
        index += jump * SPF
        sent.append(frame(k, index, tp.FLAG_OVERFLOW if jump else 0, payload=tagged(k)))
        index += SPF
    fates = draw(st.lists(st.sampled_from(["ok"] * 8 + ["lost", "index", "counter"]), min_size=n, max_size=n))
    # forgeries are single events: a genuine frame arrives between two (two headers forged alike in a row
    # are a new line the device really follows, as far as any host can tell)
    previous = "ok"
    for k, fate in enumerate(fates):
        if fate in ("index", "counter") and previous in ("index", "counter"):
            fates[k] = fate = "ok"
        previous = previous if fate == "lost" else fate
    received = []
    for f, fate in zip(sent, fates, strict=True):
        if fate == "ok":
            received.append(f)
        elif fate == "index":
            received.append(frame(f.counter, f.first_index + draw(FORGED_DELTAS), f.flags, payload=f.payload))
        elif fate == "counter":
            forged = (f.counter + draw(st.integers(1, 2**32 - 1))) % 2**32
            received.append(frame(forged, f.first_index, f.flags, payload=f.payload))
    return sent, received, fates, index


@settings(max_examples=400, deadline=None)
@given(streams())
def test_nothing_lands_at_a_wrong_index_and_lost_is_exact(stream):
    sent, received, fates, end_index = stream
    c = counts()
    tracker = tp.StreamTracker(MASK, SPF, c)
    used = [out for f in received for out in tracker.feed(f)] + tracker.end(stop(len(sent), end_index))
    truth = {bytes(f.payload): f.first_index for f in sent}
    for index, f in used:  # every frame used is a genuine one, at its genuine index
        assert truth[bytes(f.payload)] == index
    assert len({bytes(f.payload) for _, f in used}) == len(used)
    assert c["lost_samples"] == end_index - SPF * len(used)  # lost == everything not delivered, exactly
    if all(fate in ("ok", "lost") for fate in fates):  # no forgery: every frame received is used
        assert [f.counter for _, f in used] == [f.counter for f in received]
        assert c["rejected_frames"] == 0
    assert all(np.diff([index for index, _ in used]) > 0)
