"""SpectrobotCameraConfig: one flat, validated description of a tactile camera.

`{type: spectrobot}` alone is complete: the simulated sensor at the paper's reference condition
(20 kS/s, n_FFT 512, 0-10 kHz, 224 x 224 at 30 fps). Every setting is checked here, once, and a bad one
raises a ValueError naming the field, the value and what is allowed.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from lerobot.cameras.configs import CameraConfig

from .dsp.spectrogram import SpectrogramSettings, settings_problems
from .sensors import chain_for_source, sensor_preset
from .sources.base import SOURCE_TYPES, source_class

SPECTROGRAM_FIELDS = ("n_fft", "f_min", "f_max", "db_min", "db_max", "window", "tukey_alpha", "width", "height")


@CameraConfig.register_subclass("spectrobot")
@dataclass(kw_only=True)
class SpectrobotCameraConfig(CameraConfig):
    # where the samples come from
    source: str = "simulated"
    channel: int | str = 0  # index, or the device's channel/signal name
    sample_rate: float = 20_000.0  # S/s; checked against what the device really delivers
    # the spectrogram (see README: "The spectrogram")
    n_fft: int = 512
    f_min: float = 0.0
    f_max: float | None = None  # None: the sensor preset's band top, else Nyquist, sample_rate / 2
    db_min: float | None = None  # dB re 1 unit^2/Hz -> pixel 0; None: the sensor preset's, else -110
    db_max: float | None = None  # -> pixel 255; None: the sensor preset's, else -40
    window: str = "tukey"
    tukey_alpha: float = 0.25
    # the image (CameraConfig's own fields, with the paper's defaults)
    fps: int | None = 30
    width: int | None = 224
    height: int | None = 224
    # simulated source
    seed: int = 0
    paced: bool = True  # False: as fast as the consumer takes samples (tests, benchmarks)
    # openDAQ source
    connection: str = ""  # openDAQ connection string, e.g. daq.nd://192.168.1.20
    channel_properties: dict[str, Any] = field(default_factory=dict)
    device_properties: dict[str, Any] = field(default_factory=dict)
    # Teensy 4.1 + ADS8688 source
    port: str = ""  # serial port, e.g. /dev/ttyACM0
    range: float = 10.24  # ADS8688 input range in V (see README: Teensy)
    unipolar: bool = False
    # the sensor (README: Sensor presets): a preset fills the fields above and below that are left at None
    sensor: str | None = None  # one of sensors.SENSORS, e.g. iepe_dragonfly
    sensitivity: float | None = None  # V per unit; applied only to sources that deliver volts
    unit: str | None = None  # the physical unit after the sensitivity conversion
    # the camera
    warmup_s: float = 0.0  # extra time connect() waits after the first frame
    blank: bool = False  # ablation: connect and stream as usual, but every frame is a constant image
    blank_level: int = 0  # the blank image's grey level, 0..255

    def __post_init__(self) -> None:
        problems: list[str] = self._apply_sensor_preset()
        if self.source not in SOURCE_TYPES:
            problems.append(f"source={self.source!r} is invalid: allowed {sorted(SOURCE_TYPES)}")
        if not isinstance(self.fps, int) or isinstance(self.fps, bool) or self.fps <= 0:
            problems.append(f"fps={self.fps!r} is invalid: it must be a positive whole number of frames per second")
        if not isinstance(self.channel, int | str) or isinstance(self.channel, bool):
            problems.append(f"channel={self.channel!r} is invalid: give an index or a channel name")
        if self.warmup_s < 0:
            problems.append(f"warmup_s={self.warmup_s!r} is invalid: it must be >= 0 seconds")
        problems += self._sensor_problems()
        problems += settings_problems(self.spectrogram_values())
        if not problems:
            problems += source_class(self.source).settings_problems(self.settings())
        if problems:
            raise ValueError("Invalid spectrobot camera config: " + "; ".join(problems))

    def _apply_sensor_preset(self) -> list[str]:
        """Fill the preset fields left at None: from the `sensor` preset (its chain picked by `source`),
        else the package defaults. An explicitly given value always wins."""
        defaults: dict[str, Any] = {"db_min": -110.0, "db_max": -40.0}
        problems = []
        if self.sensor is not None:
            try:
                preset = sensor_preset(self.sensor)
            except ValueError as exc:
                problems.append(str(exc))
            else:
                chain = preset.chain(chain_for_source(self.source))
                fs = self.sample_rate
                nyquist = fs / 2.0 if isinstance(fs, int | float) and fs > 0 else None
                defaults = {"db_min": chain.db_min, "db_max": chain.db_max, "unit": preset.unit,
                            "sensitivity": preset.sensitivity,
                            "f_max": chain.f_max if nyquist is None else min(chain.f_max, nyquist)}
        for name, value in defaults.items():
            if getattr(self, name) is None:
                setattr(self, name, value)
        return problems

    def _sensor_problems(self) -> list[str]:
        problems = []
        s = self.sensitivity
        if s is not None and (isinstance(s, bool) or not isinstance(s, int | float) or not 0 < s < float("inf")):
            problems.append(f"sensitivity={s!r} is invalid: it must be a positive number of volts per unit")
        if self.unit is not None and (not isinstance(self.unit, str) or not self.unit.strip()):
            problems.append(f"unit={self.unit!r} is invalid: give the physical unit's symbol, e.g. 'g', 'N', 'um/m'")
        level = self.blank_level
        if isinstance(level, bool) or not isinstance(level, int) or not 0 <= level <= 255:
            problems.append(f"blank_level={level!r} is invalid: it must be a whole grey level from 0 to 255")
        return problems

    def spectrogram_values(self) -> dict[str, Any]:
        values = {name: getattr(self, name) for name in SPECTROGRAM_FIELDS}
        values["sample_rate"] = self.sample_rate
        return values

    def spectrogram_settings(self) -> SpectrogramSettings:
        return SpectrogramSettings(**self.spectrogram_values())

    def settings(self) -> dict[str, Any]:
        """All fields as a plain mapping, as the source backends read them."""
        values = asdict(self)
        values["type"] = self.type
        return values
