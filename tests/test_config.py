"""Every invalid setting is refused when the config is made, naming the field, the value and what is
allowed; a source is a typed choice that owns its fields, and a dump shows only the fields that apply."""

from __future__ import annotations

import math

import draccus
import pytest

from spectrobot_lerobot import SpectrobotCameraConfig
from spectrobot_lerobot.config import camera_config, source_names
from spectrobot_lerobot.sim.world_source import SimWorldSourceConfig
from spectrobot_lerobot.sources import OpenDAQSourceConfig, SimulatedSourceConfig, TeensySourceConfig

NAN, INF = math.nan, math.inf


def test_defaults_are_complete_and_the_paper_reference():
    cfg = SpectrobotCameraConfig()
    s = cfg.spectrogram_settings()
    assert cfg.type == "spectrobot" and cfg.source.type == "simulated" and cfg.sample_rate == 20_000
    assert (s.sample_rate, s.n_fft, s.f_min, s.band_max, s.db_min, s.db_max) == (20_000, 512, 0, 10_000, -110, -40)
    assert (cfg.width, cfg.height, cfg.fps) == (224, 224, 30)


def test_every_backend_is_a_registered_source_type():
    assert {"simulated", "opendaq", "teensy", "sim_world"} <= set(source_names())


def test_a_mapping_decodes_into_the_typed_source_as_lerobot_decodes_its_configs():
    cfg = camera_config({"type": "spectrobot", "sensor": "iepe_dragonfly", "n_fft": 256,
                         "source": {"type": "teensy", "port": "/dev/ttyACM0", "channel": 2, "range": 5.12}})
    assert isinstance(cfg.source, TeensySourceConfig)
    assert (cfg.source.port, cfg.source.channel, cfg.source.range, cfg.n_fft) == ("/dev/ttyACM0", 2, 5.12, 256)
    assert isinstance(camera_config({"source": {"channel": 3}}).source, SimulatedSourceConfig)  # no type: simulated
    assert isinstance(camera_config({}, default_source="sim_world").source, SimWorldSourceConfig)


def test_an_unknown_source_type_is_refused_naming_it():
    with pytest.raises(ValueError, match="webcam"):
        camera_config({"source": {"type": "webcam", "channel": 1}})


def test_a_dump_shows_only_the_fields_that_apply():
    dumped = draccus.encode(SpectrobotCameraConfig())
    assert dumped["source"] == {"type": "simulated", "channel": 0, "sample_rate": 20_000.0, "seed": 0, "paced": True}
    for name in ("port", "range", "unipolar", "connection", "channel_properties", "seed", "paced", "sample_rate"):
        assert name not in dumped
    teensy = draccus.encode(SpectrobotCameraConfig(source=TeensySourceConfig(port="/dev/ttyACM0")))["source"]
    assert set(teensy) == {"type", "channel", "sample_rate", "port", "range", "unipolar"}


def test_the_config_round_trips_through_draccus():
    cfg = SpectrobotCameraConfig(source=OpenDAQSourceConfig(connection="daq.nd://127.0.0.1", channel="AI0",
                                                            channel_properties={"Range": "10 V"}), n_fft=1024)
    assert draccus.decode(SpectrobotCameraConfig, draccus.encode(cfg)) == cfg


CAMERA_CASES = [
    ({"n_fft": 1000}, ["n_fft=1000", "power of two"]),
    ({"n_fft": 131072}, ["n_fft=131072", "16 to 65536"]),
    ({"n_fft": 512.0}, ["n_fft=512.0", "power of two"]),
    ({"f_max": 10_001}, ["f_max=10001", "Nyquist"]),
    ({"f_min": 5_000, "f_max": 5_000}, ["f_min=5000", "below f_max"]),
    ({"f_min": "0"}, ["f_min='0'", "a number >= 0 Hz"]),
    ({"f_max": NAN}, ["f_max=nan", "finite"]),
    ({"db_min": -40, "db_max": -40}, ["db_min=-40", "db_max=-40"]),
    ({"db_min": NAN}, ["db_min=nan", "finite"]),
    ({"db_max": INF}, ["db_max=inf", "finite"]),
    ({"db_min": -INF}, ["db_min=-inf", "finite"]),
    ({"width": 0}, ["width=0", "from 1 to 4096"]),
    ({"width": 100_000}, ["width=100000", "from 1 to 4096"]),
    ({"height": -1}, ["height=-1", "from 1 to 4096"]),
    ({"height": 1.5}, ["height=1.5", "whole number"]),
    ({"fps": 0}, ["fps=0", "from 1 to 240"]),
    ({"fps": 10**9}, ["fps=1000000000", "from 1 to 240"]),
    ({"fps": True}, ["fps=True", "whole number"]),
    ({"window": "kaiser"}, ["window='kaiser'", "'tukey', 'hann'"]),
    ({"tukey_alpha": NAN}, ["tukey_alpha=nan", "from 0 to 1"]),
    ({"warmup_s": NAN}, ["warmup_s=nan", "finite"]),
    ({"warmup_s": INF}, ["warmup_s=inf", "finite"]),
    ({"warmup_s": -1}, ["warmup_s=-1", "from 0 to 600 s"]),
    ({"blank": "yes"}, ["blank='yes'", "true or false"]),
    ({"blank_level": 256}, ["blank_level=256", "from 0 to 255"]),
    ({"sensitivity": NAN}, ["sensitivity=nan", "finite"]),
    ({"sensitivity": 0}, ["sensitivity=0", "> 0"]),
    ({"source": "webcam"}, ["source='webcam'", "simulated", "opendaq", "teensy", "sim_world"]),
    ({"n_fft": 8192, "width": 4096}, ["n_fft=8192, width=4096", "samples"]),
]


@pytest.mark.parametrize(("changes", "names"), CAMERA_CASES, ids=[str(c) for c, _ in CAMERA_CASES])
def test_invalid_camera_values_raise_naming_field_value_and_allowed(changes, names):
    with pytest.raises(ValueError) as err:
        SpectrobotCameraConfig(**changes)
    for name in names:
        assert name in str(err.value)


SOURCE_CASES = [
    (SimulatedSourceConfig, {"sample_rate": 400_000}, ["source.sample_rate=400000", "200000"]),
    (SimulatedSourceConfig, {"sample_rate": INF}, ["source.sample_rate=inf", "finite"]),
    (SimulatedSourceConfig, {"sample_rate": 1e-300}, ["sample_rate=1e-300", "from 100"]),
    (SimulatedSourceConfig, {"channel": 8}, ["source.channel=8", "0..7"]),
    (SimulatedSourceConfig, {"channel": True}, ["source.channel=True"]),
    (SimulatedSourceConfig, {"seed": "abc"}, ["source.seed='abc'", "whole number"]),
    (SimulatedSourceConfig, {"seed": 1.7}, ["source.seed=1.7", "whole number"]),
    (SimulatedSourceConfig, {"seed": -1}, ["source.seed=-1", ">= 0"]),
    (SimulatedSourceConfig, {"paced": "no"}, ["source.paced='no'", "true or false"]),
    (TeensySourceConfig, {}, ["source.port=''", "/dev/ttyACM0"]),
    (TeensySourceConfig, {"port": "/dev/x", "range": 3.0}, ["source.range=3.0", "10.24"]),
    (TeensySourceConfig, {"port": "/dev/x", "unipolar": "yes"}, ["source.unipolar='yes'", "true or false"]),
    (TeensySourceConfig, {"port": "/dev/x", "channel": 9}, ["source.channel=9", "0..7"]),
    (TeensySourceConfig, {"port": "/dev/x", "sample_rate": 600_000}, ["source.sample_rate=600000", "500000"]),
    (OpenDAQSourceConfig, {"connection": "192.168.1.20"}, ["source.connection='192.168.1.20'", "daq.nd://"]),
    (OpenDAQSourceConfig, {"connection": "daq.nd://x", "channel_properties": [1]}, ["source.channel_properties"]),
    (SimWorldSourceConfig, {"channel": 1}, ["source.channel=1", "channel 0"]),
]


@pytest.mark.parametrize(("cls", "changes", "names"), SOURCE_CASES, ids=[f"{c.__name__}-{ch}" for c, ch, _ in
                                                                          SOURCE_CASES])
def test_invalid_source_values_name_the_source_field(cls, changes, names):
    with pytest.raises(ValueError) as err:
        SpectrobotCameraConfig(source=cls(**changes))
    for name in names:
        assert name in str(err.value)


def test_the_source_sample_rate_bounds_the_band():
    with pytest.raises(ValueError, match="f_max=20000"):
        SpectrobotCameraConfig(source=SimulatedSourceConfig(sample_rate=20_000), f_max=20_000)
    assert SpectrobotCameraConfig(source=SimulatedSourceConfig(sample_rate=200_000)).spectrogram_settings().band_max \
        == 100_000
