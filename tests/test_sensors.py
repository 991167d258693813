"""Sensor presets: the paper's seven sensors, explicit fields win, volts are converted in the camera."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from spectrobot_lerobot import SpectrobotCamera, SpectrobotCameraConfig, render_spectrogram
from spectrobot_lerobot.sensors import SENSORS, sensor_preset
from spectrobot_lerobot.sources import SimulatedSourceConfig, SourceConfig, TeensySourceConfig
from spectrobot_lerobot.sources.base import ChannelInfo, SourceSpec
from spectrobot_lerobot.sources.simulated import SimulatedSignal, SimulatedSource

DOCS = Path(__file__).resolve().parents[1] / "docs" / "reference.md"  # its sensor presets table

PAPER_UNITS = {
    "mems_accelerometer": "g", "iepe_accelerometer": "g", "iepe_load_cell": "N", "strain_gauge": "um/m",
    "iepe_dragonfly": "um/m", "passive_dragonfly": "um/m", "pzt_disk": "V",
}


def test_the_papers_seven_sensors_with_their_units():
    assert {name: p.unit for name, p in SENSORS.items() if p.from_paper} == PAPER_UNITS
    assert {name for name, p in SENSORS.items() if not p.from_paper} == {"contact_microphone"}
    assert {n for n, p in SENSORS.items() if p.evaluated_on_teensy} == {"mems_accelerometer", "iepe_dragonfly",
                                                                        "pzt_disk"}
    for preset in SENSORS.values():
        assert preset.sensitivity > 0 and preset.good and preset.bad
        for chain in preset.chains.values():
            assert chain.db_min < chain.db_max and chain.f_max > 0


def test_no_sensor_keeps_todays_defaults():
    cfg = SpectrobotCameraConfig()
    assert (cfg.sensor, cfg.sensitivity, cfg.unit, cfg.f_max, cfg.db_min, cfg.db_max) == (None, None, None, None,
                                                                                          -110.0, -40.0)
    assert cfg.spectrogram_settings().band_max == 10_000


@pytest.mark.parametrize("name", sorted(SENSORS))
def test_a_preset_fills_what_is_not_given(name):
    preset = sensor_preset(name)
    chain = preset.chain("daq")
    cfg = SpectrobotCameraConfig(sensor=name, source=SimulatedSourceConfig(sample_rate=200_000))
    assert (cfg.unit, cfg.sensitivity) == (preset.unit, preset.sensitivity)
    assert (cfg.db_min, cfg.db_max, cfg.f_max) == (chain.db_min, chain.db_max, min(chain.f_max, 100_000))


def test_the_preset_band_is_clamped_to_nyquist_but_an_explicit_f_max_is_not():
    assert SpectrobotCameraConfig(sensor="iepe_dragonfly").f_max == 10_000  # 100 kHz sensor at 20 kS/s
    with pytest.raises(ValueError, match="f_max=20000"):
        SpectrobotCameraConfig(sensor="iepe_dragonfly", f_max=20_000)


def test_explicit_fields_override_the_preset():
    cfg = SpectrobotCameraConfig(sensor="iepe_load_cell", db_min=-95, f_max=4_000, sensitivity=0.0225, unit="lbf")
    assert (cfg.db_min, cfg.db_max, cfg.f_max) == (-95, sensor_preset("iepe_load_cell").chain("daq").db_max, 4_000)
    assert (cfg.sensitivity, cfg.unit) == (0.0225, "lbf")
    # an explicit value equal to the package default still wins over the preset
    assert SpectrobotCameraConfig(sensor="pzt_disk", db_max=-40).db_max == -40


def test_the_teensy_source_takes_the_low_cost_chain():
    cfg = SpectrobotCameraConfig(sensor="pzt_disk", source=TeensySourceConfig(port="/dev/ttyACM0"))
    chain = sensor_preset("pzt_disk").chain("teensy")
    assert (cfg.db_min, cfg.db_max) == (chain.db_min, chain.db_max)
    assert chain.db_min > sensor_preset("pzt_disk").chain("daq").db_min  # a noisier chain, a higher floor


def test_the_soundcard_source_takes_the_soundcard_chain_where_a_preset_has_one():
    from spectrobot_lerobot.sources.soundcard import SoundcardSourceConfig

    for name in ("pzt_disk", "contact_microphone"):  # the sound-card chain's voltage sensors
        cfg = SpectrobotCameraConfig(sensor=name, source=SoundcardSourceConfig(device="USB", sample_rate=48_000))
        chain = sensor_preset(name).chain("soundcard")
        assert (cfg.db_min, cfg.db_max, cfg.f_max) == (chain.db_min, chain.db_max, min(chain.f_max, 24_000))
    with pytest.raises(ValueError, match="sensor='strain_gauge' has no preset for the 'soundcard'.*daq, teensy"):
        SpectrobotCameraConfig(sensor="strain_gauge", source=SoundcardSourceConfig(device="USB"))


@pytest.mark.parametrize(("changes", "names"), [
    ({"sensor": "geophone"}, ["sensor='geophone'", "iepe_dragonfly", "pzt_disk", "mems_accelerometer"]),
    ({"sensitivity": 0}, ["sensitivity=0", "> 0"]),
    ({"sensitivity": -0.1}, ["sensitivity=-0.1", "V per unit"]),
    ({"unit": ""}, ["unit=''"]),
    ({"sensor": "pzt_disk", "db_min": -30}, ["db_min=-30", "db_max=-45"]),
])
def test_invalid_sensor_settings_name_the_field(changes, names):
    with pytest.raises(ValueError) as err:
        SpectrobotCameraConfig(**changes)
    for name in names:
        assert name in str(err.value)


def test_docs_table_lists_every_preset():
    text = DOCS.read_text()
    for name, preset in SENSORS.items():
        assert f"`{name}`" in text and preset.reference in text


class VoltSource(SimulatedSource):
    """The simulated signal, but reported in volts, as a real IEPE channel would be."""

    kind = "test_volts"

    def _add_channel(self, channel, options):
        info = super()._add_channel(channel, options)
        return ChannelInfo(info.key, info.name, info.sample_rate, "V")

    @classmethod
    def find(cls):
        return []


@SourceConfig.register_subclass("test_volts")
@dataclass(kw_only=True)
class VoltSourceConfig(SimulatedSourceConfig):
    @classmethod
    def source_class(cls):
        return VoltSource

    def spec(self) -> SourceSpec:
        return SourceSpec("test_volts", f"seed={self.seed}", super().spec().options)


def _frame_and_samples(cam: SpectrobotCamera) -> tuple[np.ndarray, np.ndarray]:
    cam.connect()
    try:
        time.sleep(0.6)  # a full history at n_fft=64 (0.36 s)
        with cam._cond:
            frame, info = cam._frame, cam._info
        first = cam._maker.engine.origin
        return frame, SimulatedSignal(0, 20_000).generate(0, first, info.newest_index + 1 - first)
    finally:
        cam.disconnect()


def test_a_volt_source_is_divided_by_the_sensitivity_before_the_spectrogram():
    cfg = SpectrobotCameraConfig(source=VoltSourceConfig(), sensor="iepe_dragonfly", n_fft=64)
    cam = SpectrobotCamera(cfg)
    frame, x = _frame_and_samples(cam)
    assert cam.unit == "um/m"
    settings = {k: getattr(cfg, k) for k in ("n_fft", "f_max", "db_min", "db_max")}
    np.testing.assert_array_equal(frame, render_spectrogram(x / 0.010, 20_000.0, **settings))
    assert not np.array_equal(frame, render_spectrogram(x, 20_000.0, **settings))


def test_a_source_already_in_physical_units_is_not_rescaled():
    cfg = SpectrobotCameraConfig(sensor="mems_accelerometer", n_fft=64)  # simulated: already in g
    cam = SpectrobotCamera(cfg)
    frame, x = _frame_and_samples(cam)
    assert cam.unit == "g"
    settings = {k: getattr(cfg, k) for k in ("n_fft", "f_max", "db_min", "db_max")}
    np.testing.assert_array_equal(frame, render_spectrogram(x, 20_000.0, **settings))
