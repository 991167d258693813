"""The simulated sensor: deterministic, index-exact, paced, inside the default dB window."""

from __future__ import annotations

import time
from itertools import pairwise

import numpy as np
import pytest

from spectrobot_lerobot.dsp import SpectrogramSettings, spectrogram_psd
from spectrobot_lerobot.errors import SourceConfigError
from spectrobot_lerobot.sources import SourceSpec, acquire_source, release_source
from spectrobot_lerobot.sources.simulated import SimulatedSignal, SimulatedSource


def test_signal_is_a_function_of_seed_channel_and_index_only():
    sig = SimulatedSignal(seed=4, sample_rate=20_000)
    whole = sig.generate(2, 0, 50_000)
    pieces = np.concatenate([sig.generate(2, a, b - a) for a, b in ((0, 1), (1, 4_097), (4_097, 33_333),
                                                                     (33_333, 50_000))])
    np.testing.assert_array_equal(whole, pieces)
    np.testing.assert_array_equal(whole, SimulatedSignal(seed=4, sample_rate=20_000).generate(2, 0, 50_000))
    assert not np.array_equal(whole, SimulatedSignal(seed=5, sample_rate=20_000).generate(2, 0, 50_000))
    assert not np.array_equal(whole, sig.generate(3, 0, 50_000))


@pytest.mark.parametrize("fs", [20_000.0, 200_000.0])
def test_levels_sit_inside_the_default_db_window(fs):
    x = SimulatedSignal(seed=0, sample_rate=fs).generate(0, 0, int(6 * fs))
    n_fft = 512 if fs == 20_000 else 4096
    _, _, psd = spectrogram_psd(x, fs, n_fft=n_fft)
    db = 10 * np.log10(psd)
    floor, peak = np.median(db), db.max()
    assert -105 < floor < -95  # the noise floor is visible, not black
    assert -60 < peak < -30  # impacts stand 40 dB and more above the floor


def test_paced_source_delivers_real_time_and_contiguous_blocks():
    # bounds that hold on a busy machine: never ahead of the wall clock (a starved reader thread only
    # delivers later, and then catches up); "not behind" is a generous deadline, not a timed assertion
    src = acquire_source(SourceSpec("simulated", "seed=1", {"sample_rate": 20_000.0, "paced": True}), SimulatedSource)
    try:
        opened = time.monotonic()
        sub = src.subscribe(3)
        blocks = []
        while sum(len(b.data) for b in blocks) < 0.25 * 20_000:
            assert time.monotonic() - opened < 30, "a paced source stopped delivering"
            blocks += sub.read(timeout=0.1)
        assert src._t0 is not None
        due = (time.monotonic() - src._t0) * 20_000  # what the wall clock allows since the stream started
    finally:
        release_source(src)
    assert blocks[-1].end_index <= due  # real time, never ahead (unpaced, it would be far ahead)
    assert all(a.end_index == b.first_index for a, b in pairwise(blocks))
    first = blocks[0]
    np.testing.assert_array_equal(first.data, SimulatedSignal(1, 20_000).generate(3, first.first_index,
                                                                                   len(first.data)))
    assert first.device_time == pytest.approx(first.first_index / 20_000)


def test_unpaced_source_waits_for_a_slow_consumer_instead_of_dropping():
    src = acquire_source(SourceSpec("simulated", "seed=2", {"sample_rate": 200_000.0, "paced": False}), SimulatedSource)
    try:
        sub = src.subscribe(0, max_seconds=0.1)  # room for 20 000 samples
        got = []
        for _ in range(5):
            time.sleep(0.05)
            got += sub.read(timeout=0.5)
    finally:
        release_source(src)
    assert sub.dropped_samples == 0
    assert all(a.end_index == b.first_index for a, b in pairwise(got))
    assert sum(len(b.data) for b in got) >= 5 * SimulatedSource.block


def test_slow_consumer_of_a_paced_source_sees_a_counted_gap_not_a_growing_queue():
    src = acquire_source(SourceSpec("simulated", "seed=3", {"sample_rate": 200_000.0, "paced": True}), SimulatedSource)
    try:
        sub = src.subscribe(1, max_seconds=0.05)  # 10 000 samples
        time.sleep(0.4)
        blocks = sub.read()
    finally:
        release_source(src)
    assert sum(len(b.data) for b in blocks) <= 10_000 + 2_000
    assert sub.dropped_samples > 0 and blocks[0].first_index >= sub.dropped_samples


def test_two_channels_share_one_connection():
    spec = SourceSpec("simulated", "seed=0", {"sample_rate": 20_000.0, "paced": True})
    a, b = acquire_source(spec, SimulatedSource), acquire_source(spec, SimulatedSource)
    try:
        assert a is b
        with pytest.raises(ValueError, match="already open with settings"):
            acquire_source(SourceSpec("simulated", "seed=0", {"sample_rate": 40_000.0, "paced": True}), SimulatedSource)
    finally:
        release_source(a)
        release_source(b)


def test_unknown_channel_lists_the_allowed_ones():
    src = acquire_source(SourceSpec("simulated", "seed=0", {"sample_rate": 20_000.0, "paced": True}), SimulatedSource)
    try:
        with pytest.raises(SourceConfigError, match=r"allowed 0..7"):
            src.subscribe("AI9")
    finally:
        release_source(src)


def test_settings_geometry_for_the_fastest_condition_is_generated_fast_enough():
    s = SpectrogramSettings(sample_rate=200_000.0, n_fft=4096)
    x = SimulatedSignal(0, 200_000).generate(7, 0, s.history)
    assert x.shape == (s.history,) and np.isfinite(x).all()
