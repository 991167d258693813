"""Configuration-time checks of the openDAQ source: no device I/O, no openDAQ Instance."""

from __future__ import annotations

import pytest

from spectrobot_lerobot.config import SpectrobotCameraConfig
from spectrobot_lerobot.sources.opendaq import OpenDAQSource, _freeze, domain_timing, rates_differ


def settings(**overrides):
    base = {"connection": "daq.nd://127.0.0.1", "channel": "AI0", "sample_rate": 20_000.0,
            "channel_properties": {}, "device_properties": {}}
    return {**base, **overrides}


@pytest.mark.parametrize("connection", ["daq.nd://192.168.1.20", "daq.ns://10.0.0.2:7420", "daqref://device0",
                                        "daq.opcua://[::1]:4840"])
def test_good_connection_strings_pass(connection):
    assert OpenDAQSource.settings_problems(settings(connection=connection)) == []


@pytest.mark.parametrize("connection", ["", "   ", "192.168.1.20", "daq.nd:/host", "daq.nd://", "://host",
                                        "daq nd://host"])
def test_malformed_connection_names_the_field_and_examples(connection):
    problems = OpenDAQSource.settings_problems(settings(connection=connection))
    assert len(problems) == 1
    assert "connection=" in problems[0] and "daq.nd://" in problems[0]


def test_config_rejects_a_malformed_connection_at_once():
    with pytest.raises(ValueError, match="connection="):
        SpectrobotCameraConfig(source="opendaq", connection="192.168.1.20")


@pytest.mark.parametrize("bad", [{"channel": -1}, {"channel": ""}, {"channel_properties": {"": 1}},
                                 {"device_properties": ["Range"]}, {"sample_rate": 0}])
def test_other_bad_settings_are_named(bad):
    problems = OpenDAQSource.settings_problems(settings(**bad))
    assert problems and list(bad)[0] in problems[0]


def test_spec_puts_device_settings_in_the_spec_and_channel_settings_apart():
    spec, channel, options = OpenDAQSource.spec_for(settings(
        device_properties={"GlobalSampleRate": 20000}, channel_properties={"Amplitude": 0.5}))
    assert (spec.kind, spec.address, channel) == ("opendaq", "daq.nd://127.0.0.1", "AI0")
    assert spec.options["sample_rate"] == 20_000.0
    hash(tuple(spec.options.items()))  # device-wide options are hashable, so shares compare cleanly
    assert spec.options["device_properties"] == _freeze({"GlobalSampleRate": 20000})
    assert options == {"channel_properties": {"Amplitude": 0.5}}


def test_rate_tolerance_is_a_tenth_of_a_percent():
    assert not rates_differ(20_019.0, 20_000.0)
    assert rates_differ(20_021.0, 20_000.0)
    assert domain_timing(None) is None


# ---- the reader's fast paths (no device: a channel state fed by hand) ----------------------------
def _fed_source(delta: int = 5):
    from fractions import Fraction

    from spectrobot_lerobot.sources.base import SourceSpec
    from spectrobot_lerobot.sources.opendaq import DomainTiming, _Channel

    source = OpenDAQSource(SourceSpec("opendaq", "daq.nd://127.0.0.1"))
    state = _Channel("sig", "AI0", None, None, DomainTiming(delta, Fraction(1, 1_000_000)), "V")
    published: list[tuple[int, int, float]] = []
    source._publish = lambda key, data, index, device_time, rate: published.append((index, len(data), device_time))
    return source, state, published


def test_evenly_spaced_read_is_one_block_with_an_exact_device_time():
    import numpy as np

    source, state, published = _fed_source()
    first = 1_765_000_000_123_455  # 1 us ticks since 1970; float(first) * 1e-6 would be 1 ulp off here
    ticks = first + 5 * np.arange(4000, dtype=np.int64)
    source._deliver(state, np.zeros(4000), ticks)
    source._deliver(state, np.zeros(10), ticks[-1] + 5 + 5 * np.arange(10, dtype=np.int64))
    assert published == [(0, 4000, float(state.timing.resolution * first)),
                         (4000, 10, float(state.timing.resolution * (first + 5 * 4000)))]
    assert state.lost_samples == 0


def test_a_gap_inside_one_read_splits_it_and_is_counted():
    import numpy as np

    source, state, published = _fed_source()
    ticks = 5 * np.concatenate((np.arange(100), np.arange(130, 200))).astype(np.int64)
    source._deliver(state, np.zeros(len(ticks)), ticks)
    assert [(index, n) for index, n, _ in published] == [(0, 100), (130, 70)]
    assert state.lost_samples == 30


def test_reads_are_capped_so_a_backlog_comes_in_blocks_of_the_usual_size():
    _, state, _ = _fed_source(delta=5)  # 200 kS/s
    assert state.max_read == 10_000
