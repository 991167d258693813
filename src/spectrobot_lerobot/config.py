"""SpectrobotCameraConfig: the spectrogram, image and sensor settings of a tactile camera, plus its typed
`source` (one config class per acquisition backend, chosen by `source.type`).

`{type: spectrobot}` alone is complete: the simulated sensor at the paper's reference condition
(20 kS/s, n_FFT 512, 0-10 kHz, 224 x 224 at 30 fps). Every setting is checked where it is declared,
once, and a bad one raises a ValueError naming the field (`n_fft=...`, `source.port=...`), the value and
what is allowed:

    tactile:
      type: spectrobot
      sensor: iepe_dragonfly
      source: {type: opendaq, connection: "daq.nd://192.168.1.20", channel: AI0, sample_rate: 20000}
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import draccus
from lerobot.cameras.configs import CameraConfig

from .checks import bool_problem, number_problem, text_problem
from .dsp.spectrogram import SpectrogramSettings, settings_problems
from .sensors import sensor_preset
from .sources import SimulatedSourceConfig, SourceConfig

SPECTROGRAM_FIELDS = ("n_fft", "f_min", "f_max", "db_min", "db_max", "window", "tukey_alpha", "width", "height")
DEFAULT_DB_WINDOW = (-110.0, -40.0)
MAX_FPS = 240
MAX_WARMUP_S = 600.0
MAX_DECIMATE = 64


@CameraConfig.register_subclass("spectrobot")
@dataclass(kw_only=True)
class SpectrobotCameraConfig(CameraConfig):
    # where the samples come from (README: Sources); the default is the simulated sensor
    source: SourceConfig = field(default_factory=SimulatedSourceConfig)
    # up to three channels of the source in the image's R, G, B planes (default: source.channel, grey)
    channels: list[int | str] | None = None
    # anti-aliased decimation before the spectrogram: the image is made at source.sample_rate / decimate
    decimate: int = 1
    # the spectrogram (README: The spectrogram)
    n_fft: int = 512  # FFT length, a power of two; hop n_fft/2 (50 percent overlap)
    f_min: float = 0.0  # Hz, bottom of the band shown
    f_max: float | None = None  # Hz, top of the band; None: the sensor preset's band top, else Nyquist
    db_min: float | None = None  # dB re 1 unit^2/Hz mapped to pixel 0; None: the sensor preset's, else -110
    db_max: float | None = None  # dB re 1 unit^2/Hz mapped to pixel 255; None: the sensor preset's, else -40
    window: str = "tukey"  # PSD window: tukey or hann
    tukey_alpha: float = 0.25  # the Tukey window's taper fraction
    # the image (CameraConfig's own fields, with the paper's defaults)
    fps: int | None = 30  # frames per second
    width: int | None = 224  # time columns
    height: int | None = 224  # frequency rows
    # the sensor (README: Sensor presets): a preset fills the fields above and below that are left at None
    sensor: str | None = None  # one of sensors.SENSORS, e.g. iepe_dragonfly
    sensitivity: float | None = None  # V per unit; applied only to sources that deliver volts
    unit: str | None = None  # the physical unit after the sensitivity conversion
    # the camera
    raw_dir: Path | None = None  # keep every received sample, frame and delivery here (README: raw sidecar)
    warmup_s: float = 0.0  # extra time connect() waits after the first full frame
    blank: bool = False  # ablation: connect and stream as usual, but every frame is a constant image
    blank_level: int = 0  # the blank image's grey level, 0..255
    # play the source to an audio output while the camera streams (spectrobot-listen's settings, e.g.
    # {output: default, gain_db: 20}): the teleoperator hears the sensor inside lerobot-record itself
    listen: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        problems: list[str] = []
        if not isinstance(self.source, SourceConfig):
            problems.append(f"source={self.source!r} is invalid: give a mapping with the source's type, e.g. "
                            f"{{type: teensy, port: /dev/ttyACM0}}; types: {', '.join(sorted(source_names()))}")
        else:
            problems += self._apply_sensor_preset()
        problems += self._channel_problems()
        if (msg := number_problem("decimate", self.decimate, 1, MAX_DECIMATE, integer=True)) is not None:
            problems.append(msg)
        if self.raw_dir is not None and not isinstance(self.raw_dir, str | Path):
            problems.append(f"raw_dir={self.raw_dir!r} is invalid: give a folder path")
        elif self.raw_dir is not None:
            self.raw_dir = Path(self.raw_dir)
        if (msg := number_problem("fps", self.fps, 1, MAX_FPS, integer=True)) is not None:
            problems.append(msg + " frames per second")
        if (msg := number_problem("warmup_s", self.warmup_s, 0, MAX_WARMUP_S, unit="s")) is not None:
            problems.append(msg)
        problems += self._sensor_problems()
        if not problems:
            problems += settings_problems(self._spectrogram_values())
        if not problems:
            problems += self._listen_problems()
        if problems:
            raise ValueError("Invalid spectrobot camera config: " + "; ".join(problems))

    @property
    def sample_rate(self) -> float:
        """The source's rate (S/s), as the device delivers it."""
        return float(self.source.sample_rate)

    @property
    def spectrogram_rate(self) -> float:
        """The rate the spectrogram sees (S/s): the source's, divided by `decimate`."""
        decimate = self.decimate if isinstance(self.decimate, int) and self.decimate >= 1 else 1
        return float(self.source.sample_rate) / decimate

    def listen_config(self) -> Any:
        """The `listen` settings as a `ListenConfig` for this camera (None when not listening)."""
        if self.listen is None:
            return None
        from .cli.listen import ListenConfig  # the audio chain is needed only by cameras that play

        return ListenConfig(camera=self, **self.listen)

    def _listen_problems(self) -> list[str]:
        if self.listen is None:
            return []
        from .cli.listen import LISTEN_FIELDS

        if not isinstance(self.listen, Mapping):
            return [f"listen={self.listen!r} is invalid: give a mapping of {', '.join(LISTEN_FIELDS)}, e.g. "
                    "{output: default, gain_db: 20}"]
        unknown = sorted(set(map(str, self.listen)) - set(LISTEN_FIELDS))
        if unknown:
            return [f"listen: {', '.join(unknown)} unknown; allowed: {', '.join(LISTEN_FIELDS)}"]
        try:
            self.listen_config()
        except (ValueError, TypeError) as exc:
            return [f"listen: {str(exc).removeprefix('Invalid listen settings: ')}"]
        return []

    @property
    def channel_list(self) -> list[int | str]:
        """The source channels the image shows, in plane order."""
        return list(self.channels) if self.channels else [self.source.channel]

    def _channel_problems(self) -> list[str]:
        if self.channels is None:
            return []
        if not isinstance(self.channels, list | tuple) or not 1 <= len(self.channels) <= 3:
            return [f"channels={self.channels!r} is invalid: give one to three of the source's channels, e.g. "
                    "[0, 1, 2] (R, G, B)"]
        if len(set(map(str, self.channels))) != len(self.channels):
            return [f"channels={list(self.channels)!r} is invalid: each channel may appear once"]
        problems = []
        for channel in self.channels:
            try:
                replace(self.source, channel=channel)  # the source type's own channel check
            except ValueError as exc:
                problems.append(str(exc).removeprefix("Invalid spectrobot camera config: ")
                                .replace("source.channel=", "channels: "))
        return problems

    def _apply_sensor_preset(self) -> list[str]:
        """Fill the preset fields left at None: from the `sensor` preset (its chain picked by the source),
        else the package defaults. An explicitly given value always wins."""
        defaults: dict[str, Any] = dict(zip(("db_min", "db_max"), DEFAULT_DB_WINDOW, strict=True))
        problems = []
        if self.sensor is not None:
            try:
                preset = sensor_preset(self.sensor)
            except ValueError as exc:
                problems.append(str(exc))
            else:
                chain = preset.chain(self.source.chain)
                nyquist = self.spectrogram_rate / 2.0
                defaults = {"db_min": chain.db_min, "db_max": chain.db_max, "unit": preset.unit,
                            "sensitivity": preset.sensitivity, "f_max": min(chain.f_max, nyquist)}
        for name, value in defaults.items():
            if getattr(self, name) is None:
                setattr(self, name, value)
        return problems

    def _sensor_problems(self) -> list[str]:
        problems = []
        if self.sensitivity is not None and (msg := number_problem("sensitivity", self.sensitivity, 0,
                                                                   low_open=True, unit="V per unit")) is not None:
            problems.append(msg)
        if self.unit is not None and (msg := text_problem("unit", self.unit, "the physical unit's symbol, e.g. "
                                                          "'g', 'N', 'um/m'")) is not None:
            problems.append(msg)
        for msg in (bool_problem("blank", self.blank), number_problem("blank_level", self.blank_level, 0, 255,
                                                                      integer=True)):
            if msg is not None:
                problems.append(msg + (" grey level" if "blank_level" in msg else ""))
        return problems

    def _spectrogram_values(self) -> dict[str, Any]:
        values = {name: getattr(self, name) for name in SPECTROGRAM_FIELDS}
        values["sample_rate"] = self.spectrogram_rate
        return values

    def spectrogram_settings(self) -> SpectrogramSettings:
        return SpectrogramSettings(**self._spectrogram_values())


def source_names() -> list[str]:
    return list(SourceConfig.get_known_choices())  # type: ignore[attr-defined]


def camera_config(values: Mapping[str, Any] | SpectrobotCameraConfig | None = None,
                  default_source: str | None = None) -> SpectrobotCameraConfig:
    """A camera config from a mapping as written in YAML or `--robot.cameras` (nested `source` included),
    decoded with draccus like LeRobot's own configs; `default_source` is the source type when the mapping
    names none."""
    if isinstance(values, SpectrobotCameraConfig):
        return values
    raw = dict(values or {})
    if raw.pop("type", "spectrobot") != "spectrobot":
        raise ValueError("Invalid spectrobot camera config: type must be spectrobot")
    if default_source is not None:
        source = raw.get("source")
        if source is None:
            raw["source"] = {"type": default_source}
        elif isinstance(source, Mapping) and "type" not in source:
            raw["source"] = {"type": default_source, **source}
    try:
        return draccus.decode(SpectrobotCameraConfig, raw)
    except (draccus.utils.ParsingError, TypeError) as exc:
        raise ValueError(config_error_message(exc)) from None


def config_error_message(exc: BaseException) -> str:
    """The useful line of a draccus failure: its decoding message (it names the field) or, when a config's
    own check refused a value, that message (draccus wraps it in a ParsingError)."""
    chain: BaseException | None = exc
    while chain is not None:
        if "are not valid for SpectrobotCameraConfig" in str(chain).splitlines()[0]:
            return (f"{str(chain).splitlines()[0]}: the acquisition settings (sample_rate, channel, port, "
                    "connection, ...) belong to the source, e.g. source: {type: simulated, sample_rate: 200000}")
        if isinstance(chain, draccus.utils.DecodingError):
            return str(chain).splitlines()[0].replace('"<class ', "").strip()
        if not isinstance(chain, draccus.utils.ParsingError):
            return str(chain)
        chain = chain.__cause__ or chain.__context__
    return str(exc)
