"""Configuration-time checks of the openDAQ source: no device I/O, no openDAQ Instance."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

from spectrobot_lerobot.config import SpectrobotCameraConfig, camera_config
from spectrobot_lerobot.sources import OpenDAQSourceConfig
from spectrobot_lerobot.sources.base import SourceSpec
from spectrobot_lerobot.sources.opendaq import (
    DomainTiming,
    OpenDAQSource,
    _Channel,
    _freeze,
    domain_timing,
    rates_differ,
)


def source(**overrides) -> OpenDAQSourceConfig:
    return OpenDAQSourceConfig(**{"connection": "daq.nd://127.0.0.1", "channel": "AI0", "sample_rate": 20_000.0,
                                  **overrides})


@pytest.mark.parametrize("connection", ["daq.nd://192.168.1.20", "daq.ns://10.0.0.2:7420", "daqref://device0",
                                        "daq.opcua://[::1]:4840"])
def test_good_connection_strings_pass(connection):
    assert source(connection=connection).problems() == []


@pytest.mark.parametrize("connection", ["", "   ", "192.168.1.20", "daq.nd:/host", "daq.nd://", "://host",
                                        "daq nd://host"])
def test_malformed_connection_names_the_field_and_examples(connection):
    with pytest.raises(ValueError) as caught:
        source(connection=connection)
    message = str(caught.value)
    assert message.startswith("Invalid spectrobot camera config: ")
    assert f"source.connection={connection!r} is invalid for source type 'opendaq'" in message
    assert "'daq.nd://192.168.1.20'" in message and message.count("source.") == 1


def test_the_camera_config_refuses_a_malformed_connection_at_once():
    with pytest.raises(ValueError, match=r"source.connection='192.168.1.20' is invalid"):
        camera_config({"source": {"type": "opendaq", "connection": "192.168.1.20"}})


@pytest.mark.parametrize(("bad", "needle"), [
    ({"channel": -1}, "source.channel=-1 is invalid for source type 'opendaq'"),
    ({"channel": ""}, "source.channel='' is invalid for source type 'opendaq'"),
    ({"channel_properties": {"": 1}}, "source.channel_properties={'': 1} is invalid for source type 'opendaq'"),
    ({"device_properties": ["Range"]}, "source.device_properties=['Range'] is invalid for source type 'opendaq'"),
    ({"sample_rate": 0}, "source.sample_rate=0"),
])
def test_other_bad_settings_are_named(bad, needle):
    config = source()
    for name, value in bad.items():
        setattr(config, name, value)  # past __post_init__, to read problems() itself
    problems = config.problems()
    assert len(problems) == 1 and problems[0].startswith(needle), problems


def test_spec_puts_device_settings_in_the_spec_and_channel_settings_apart():
    config = source(connection=" daq.nd://127.0.0.1 ", device_properties={"GlobalSampleRate": 20000},
                    channel_properties={"Amplitude": 0.5})
    spec = config.spec()
    assert (spec.type, spec.address, config.channel) == ("opendaq", "daq.nd://127.0.0.1", "AI0")
    assert spec.options["sample_rate"] == 20_000.0
    hash(tuple(spec.options.items()))  # device-wide options are hashable, so shares compare cleanly
    assert spec.options["device_properties"] == _freeze({"GlobalSampleRate": 20000})
    assert config.channel_options() == {"channel_properties": {"Amplitude": 0.5}}
    assert config.source_class() is OpenDAQSource


def test_the_camera_config_carries_the_typed_source():
    cfg = SpectrobotCameraConfig(source=source(sample_rate=200_000.0), n_fft=4096)
    assert cfg.sample_rate == 200_000.0 and cfg.spectrogram_settings().band_max == 100_000.0
    decoded = camera_config({"source": {"type": "opendaq", "connection": "daq.nd://127.0.0.1", "channel": "AI0",
                                        "sample_rate": 200_000}, "n_fft": 4096})
    assert decoded.source == cfg.source


def test_rate_tolerance_is_a_tenth_of_a_percent():
    assert not rates_differ(20_019.0, 20_000.0)
    assert rates_differ(20_021.0, 20_000.0)
    assert domain_timing(None) is None


# ---- the reader's fast paths (no device: a channel state fed by hand) ----------------------------
def _fed_source(delta: int = 5):
    source = OpenDAQSource(SourceSpec("opendaq", "daq.nd://127.0.0.1"))
    state = _Channel("sig", "AI0", None, None, DomainTiming(delta, Fraction(1, 1_000_000)), "V")
    published: list[tuple[int, int, float]] = []
    source._publish = lambda key, data, index, device_time, rate: published.append((index, len(data), device_time))
    return source, state, published


def test_evenly_spaced_read_is_one_block_with_an_exact_device_time():
    source, state, published = _fed_source()
    first = 1_765_000_000_123_455  # 1 us ticks since 1970; float(first) * 1e-6 would be 1 ulp off here
    ticks = first + 5 * np.arange(4000, dtype=np.int64)
    source._deliver(state, np.zeros(4000), ticks)
    source._deliver(state, np.zeros(10), ticks[-1] + 5 + 5 * np.arange(10, dtype=np.int64))
    assert published == [(0, 4000, float(state.timing.resolution * first)),
                         (4000, 10, float(state.timing.resolution * (first + 5 * 4000)))]
    assert state.lost_samples == 0


def test_a_gap_inside_one_read_splits_it_and_is_counted():
    source, state, published = _fed_source()
    ticks = 5 * np.concatenate((np.arange(100), np.arange(130, 200))).astype(np.int64)
    source._deliver(state, np.zeros(len(ticks)), ticks)
    assert [(index, n) for index, n, _ in published] == [(0, 100), (130, 70)]
    assert state.lost_samples == 30


def test_reads_are_capped_so_a_backlog_comes_in_blocks_of_the_usual_size():
    _, state, _ = _fed_source(delta=5)  # 200 kS/s
    assert state.max_read == 10_000


def test_a_restart_in_another_clock_phase_counts_the_nearest_whole_gap():
    source, state, published = _fed_source(delta=50)  # 20 kS/s on 1 us ticks
    source._deliver(state, np.zeros(100), 50 * np.arange(100, dtype=np.int64))
    restart = 50 * 100 + 50 * 1000 + 30  # 1000 samples missing, then a clock 30 ticks (0.6 sample) out of phase
    source._deliver(state, np.zeros(10), restart + 50 * np.arange(10, dtype=np.int64))
    source._deliver(state, np.zeros(10), restart + 50 * np.arange(10, 20, dtype=np.int64))
    assert [(index, n) for index, n, _ in published] == [(0, 100), (1101, 10), (1111, 10)]
    assert state.lost_samples == 1001  # 1000.6 periods: the nearest whole number of samples
