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
