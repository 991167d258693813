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

import difflib
import re
import sys
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import draccus
from draccus.parsers.decoding import decode_choice_class, get_decoding_fn
from draccus.utils import DecodingError, ParsingError
from lerobot.cameras.configs import CameraConfig

from .checks import bool_problem, number_problem, text_problem
from .dsp.decimate import MAX_FACTOR
from .dsp.spectrogram import SpectrogramSettings, settings_problems
from .errors import CameraConfigError
from .listen import ListenSettings
from .sensors import sensor_preset
from .sources import SimulatedSourceConfig, SourceConfig
from .sources.base import source_names, source_types

SPECTROGRAM_FIELDS = ("n_fft", "f_min", "f_max", "db_min", "db_max", "window", "tukey_alpha", "width", "height")
DEFAULT_DB_WINDOW = (SpectrogramSettings.db_min, SpectrogramSettings.db_max)  # one definition: the DSP's
MAX_FPS = 240
MAX_WARMUP_S = 600.0
MAX_DECIMATE = MAX_FACTOR  # the decimator's bound, checked at configuration time


@CameraConfig.register_subclass("spectrobot")
@dataclass(kw_only=True)
class SpectrobotCameraConfig(CameraConfig):
    # where the samples come from (docs/sources.md); the default is the simulated sensor
    source: SourceConfig = field(default_factory=SimulatedSourceConfig)
    # up to three channels of the source in the image's R, G, B planes; unset: source.channel, in grey
    channels: list[int | str] | None = None
    # anti-aliased decimation before the spectrogram: the image is made at source.sample_rate / decimate
    decimate: int = 1
    # the spectrogram (docs/reference.md, "The spectrogram")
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
    # the sensor preset (docs/reference.md, "Sensor presets"), which fills the fields above and below left
    # unset: mems_accelerometer, iepe_accelerometer, iepe_load_cell, strain_gauge, iepe_dragonfly,
    # passive_dragonfly, pzt_disk or contact_microphone
    sensor: str | None = None
    sensitivity: float | None = None  # V per unit; applied only to sources that deliver volts
    unit: str | None = None  # the physical unit after the sensitivity conversion
    # the camera
    raw_dir: Path | None = None  # keep every received sample, frame and delivery here (the raw sidecar)
    warmup_s: float = 0.0  # extra time connect() waits after the first full frame
    blank: bool = False  # ablation: connect and stream as usual, but every frame is a constant image
    blank_level: int = 0  # the blank image's grey level, 0..255
    # play the source to an audio output while the camera streams (spectrobot-listen's settings, e.g.
    # {output: default, gain_db: 20}): the teleoperator hears the sensor inside lerobot-record itself
    listen: ListenSettings | None = None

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
        if self.listen is not None and not isinstance(self.listen, ListenSettings):
            problems.append(_listen_type_problem(self.listen))
        elif not problems and self.listen is not None and (listen := self.listen_problems(self.listen)):
            problems.append("listen: " + "; ".join(listen))
        if problems:
            raise CameraConfigError(problems)

    @property
    def sample_rate(self) -> float:
        """The source's rate (S/s), as the device delivers it."""
        return float(self.source.sample_rate)

    @property
    def spectrogram_rate(self) -> float:
        """The rate the spectrogram sees (S/s): the source's, divided by `decimate`."""
        decimate = self.decimate if isinstance(self.decimate, int) and self.decimate >= 1 else 1
        return float(self.source.sample_rate) / decimate

    def listen_band(self, settings: ListenSettings) -> tuple[float, float]:
        """The band (Hz) that `settings` play from this camera: by default the camera's own."""
        return settings.band_for(float(self.f_min), self.spectrogram_settings().band_max)

    def listen_problems(self, settings: ListenSettings) -> list[str]:
        """What is wrong with playing this camera's source with `settings` (its band against the rates)."""
        return settings.camera_problems(self.sample_rate, float(self.f_min), self.spectrogram_settings().band_max)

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
        return [problem for i, channel in enumerate(self.channels)  # the source type's own channel check
                for problem in self.source.channel_problems(channel, f"channels[{i}]")]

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


def _listen_type_problem(value: Any) -> str:
    return (f"listen={value!r} is invalid: give a mapping of {', '.join(ListenSettings.field_names())}, e.g. "
            "{output: default, gain_db: 20}")


def camera_config(values: Mapping[str, Any] | SpectrobotCameraConfig | None = None,
                  default_source: str | None = None) -> SpectrobotCameraConfig:
    """A camera config from a mapping as written in YAML or `--robot.cameras` (nested `source` included),
    decoded with draccus like LeRobot's own configs; `default_source` is the source type when the mapping
    names none."""
    if isinstance(values, SpectrobotCameraConfig):
        return values
    raw = dict(values or {})
    if raw.pop("type", "spectrobot") != "spectrobot":
        raise CameraConfigError("type must be spectrobot")
    if default_source is not None:
        source = raw.get("source")
        if source is None:
            raw["source"] = {"type": default_source}
        elif isinstance(source, Mapping) and "type" not in source:
            raw["source"] = {"type": default_source, **source}
    try:
        with strict_numbers():
            return draccus.decode(SpectrobotCameraConfig, raw)
    except (ParsingError, TypeError) as exc:
        raise CameraConfigError(config_error_message(exc, raw=raw)) from None


def config_error_message(exc: BaseException, prefix: Sequence[str] = (), raw: Mapping[str, Any] | None = None) -> str:
    """The one useful line of a draccus failure to decode a camera config, naming the setting (relative to
    `prefix`, the camera's own key path) and what is allowed: a config's own check (which draccus wraps in a
    ParsingError), a bool where a number belongs, an unknown setting (with the nearest name, or where it
    belongs), an unknown or malformed source. `raw` is the camera mapping as given, when known."""
    chain: BaseException | None = exc
    while chain is not None:
        if isinstance(chain, NotANumber):
            where = _dotted(chain.key_path, prefix)
            return f"{where}={chain.value!r} is invalid: it must be {chain.kind}, not true/false"
        if isinstance(chain, DecodingError):
            if (hint := _decoding_hint(chain, prefix, raw)) is not None:
                return hint
            # a union's failure (`listen: ListenSettings | None`) says why in the error under it
            if not (chain.message.startswith("Could not decode the value") and isinstance(chain.__cause__,
                                                                                        DecodingError | ParsingError)):
                where = _dotted(chain.key_path, prefix)
                return (f"{where}: " if where else "") + chain.message.splitlines()[0].replace('"<class ', "").strip()
        elif (text := str(chain)).startswith("Expected a dict for a choice class"):
            given = text.rsplit(", got ", 1)[-1]
            return (f"source={given!r} is invalid: give a mapping with the source's type, e.g. source: "
                    f"{{type: teensy, port: /dev/ttyACM0}}; types: {', '.join(sorted(source_names()))}")
        elif isinstance(chain, CameraConfigError):
            return "; ".join(chain.problems)
        elif not isinstance(chain, ParsingError):
            return str(chain)
        chain = chain.__cause__ or chain.__context__
    return "; ".join(exc.problems) if isinstance(exc, CameraConfigError) else str(exc)


def _dotted(key_path: Sequence[str], prefix: Sequence[str]) -> str:
    path = list(key_path)
    if path[:len(prefix)] == list(prefix):
        path = path[len(prefix):]
    return "".join(f"[{p}]" if p.isdigit() else f".{p}" for p in path).removeprefix(".")


def _field_names(cls: type) -> list[str]:
    return [f.name for f in fields(cls) if f.init]


def _nearest(name: str, names: Sequence[str]) -> str:
    match = difflib.get_close_matches(name, names, n=1, cutoff=0.6)
    return f"; did you mean {match[0]}?" if match else f" (settings: {', '.join(names)})"


def _decoding_hint(error: DecodingError, prefix: Sequence[str], raw: Mapping[str, Any] | None) -> str | None:
    """The message for an unknown setting or source type, with the nearest name and where a setting belongs."""
    types = source_types()
    listen = raw.get("listen") if raw is not None else None
    if list(error.key_path[len(prefix):]) == ["listen"] and not isinstance(listen, Mapping):
        return _listen_type_problem(listen)
    if (m := re.match(r"Couldn't find a choice class for '(.*)' in .*SourceConfig", error.message)) is not None:
        return (f"source.type={m[1]!r} is unknown{_nearest(m[1], sorted(types)).split(' (')[0]}; types: "
                f"{', '.join(sorted(types))}")
    m = re.match(r"The fields (.*) are not valid for (\w+)$", error.message)
    if m is None:
        return None
    unknown = re.findall(r"`([^`]+)`", m[1])
    camera_fields = _field_names(SpectrobotCameraConfig)
    if m[2] == SpectrobotCameraConfig.__name__:
        source = raw.get("source") if raw is not None else None
        current = source.get("type", "simulated") if isinstance(source, Mapping) else "simulated"
        hints = []
        for name in unknown:
            owners = [t for t, cls in types.items() if name in _field_names(cls)]
            if owners:
                owner = current if current in owners else sorted(owners)[0]
                hints.append(f"{name} is not a camera setting: the acquisition settings belong to the source, put "
                             f"`{name}` under `source: {{type: {owner}, ...}}`")
            else:
                hints.append(f"{name} is not a camera setting{_nearest(name, camera_fields)}")
        return "; ".join(hints)
    if m[2] == ListenSettings.__name__:
        return f"listen: {', '.join(unknown)} unknown; allowed: {', '.join(ListenSettings.field_names())}"
    for type_name, cls in types.items():
        if cls.__name__ == m[2]:
            names = _field_names(cls)
            return "; ".join(
                f"source.{name} is not a setting of source type {type_name!r}"
                + (f": `{name}` is the camera's own, put it beside `source`" if name in camera_fields
                   else _nearest(name, names))
                for name in unknown)
    return None


# ---- draccus decoding -----------------------------------------------------------------------------
# Bools are refused where numbers belong only while a spectrobot config is decoded: LeRobot's own configs
# keep draccus' behaviour (ACT's `replace_final_stride_with_dilation: int = False` relies on it).
_strict_numbers: ContextVar[bool] = ContextVar("spectrobot_strict_numbers", default=False)


@contextmanager
def strict_numbers() -> Iterator[None]:
    """Decode with draccus inside this block refusing a bool where an int or float belongs."""
    token = _strict_numbers.set(True)
    try:
        yield
    finally:
        _strict_numbers.reset(token)


class NotANumber(DecodingError):
    """A YAML/command-line bool where an int or float belongs (draccus alone would make `true` a 1)."""

    def __init__(self, key_path: Sequence[str], value: bool, kind: str) -> None:
        super().__init__(key_path, f"{value!r} is true/false where {kind} belongs")
        self.value, self.kind = value, kind


def _decode_int(raw_value: Any, path: Sequence[str]) -> int:
    """draccus' own int decoding, with bools refused in our configs."""
    if isinstance(raw_value, bool) and _strict_numbers.get():
        raise NotANumber(path, raw_value, "a whole number")
    try:
        if isinstance(raw_value, float):
            raise ValueError(f"Expected an int, got a float: {raw_value}")
        return int(raw_value)
    except ValueError as exc:
        raise DecodingError(path, f"Couldn't parse '{raw_value}' into an int") from exc


def _decode_float(raw_value: Any, path: Sequence[str]) -> float:
    """draccus' own float decoding, with bools refused in our configs."""
    if isinstance(raw_value, bool) and _strict_numbers.get():
        raise NotANumber(path, raw_value, "a number")
    try:
        return float(raw_value)
    except (TypeError, ValueError) as exc:
        raise DecodingError(path, f"Couldn't parse '{raw_value}' into a float") from exc


def _decode_int_or_str(raw_value: Any, path: Sequence[str]) -> int | str:
    """`int | str` (a channel or device: an index or a name) as draccus decodes the union, with bools refused
    rather than turned into the name 'True' (in our configs)."""
    if isinstance(raw_value, bool) and _strict_numbers.get():
        raise NotANumber(path, raw_value, "an index or a name")
    try:
        return _decode_int(raw_value, path)
    except (DecodingError, TypeError):
        return str(raw_value)


def _decode_camera(raw_value: Any, path: Sequence[str]) -> CameraConfig:
    """LeRobot's `dict[str, CameraConfig]` values (`--robot.cameras`), decoded as draccus decodes them. A
    refused spectrobot camera prints its one line first, then raises a DecodingError, which LeRobot's scripts
    print as their own `error: ...` (several lines where the robot is optional, as in lerobot-rollout) and
    exit on, instead of the traceback that draccus' wrapping of a ValueError would leave."""
    if not (isinstance(raw_value, Mapping) and raw_value.get("type") == "spectrobot"):
        return decode_choice_class(CameraConfig, raw_value, path)
    try:
        with strict_numbers():
            return decode_choice_class(CameraConfig, raw_value, path)
    except (ParsingError, TypeError, ValueError) as exc:
        name = path[-1] if path else "tactile"
        print(f"spectrobot: invalid camera {name!r}: {config_error_message(exc, prefix=path, raw=raw_value)}",
              file=sys.stderr)
        raise DecodingError(path, "invalid spectrobot camera (the line above says why)") from None


def _refused_camera_line(exc: BaseException) -> str | None:
    """Our one line for a draccus ParsingError that wraps a refused spectrobot camera config, else None."""
    if not isinstance(exc, ParsingError):
        return None
    chain: BaseException | None = exc
    while chain is not None:
        if isinstance(chain, CameraConfigError):
            return f"spectrobot: invalid camera: {'; '.join(chain.problems)}"
        chain = chain.__cause__ or chain.__context__
    return None


def _excepthook(kind: type[BaseException], exc: BaseException, tb: Any, fallback: Any = sys.excepthook) -> None:
    """A camera config that another config checks in its `__post_init__` (the sim env's `tactile`) reaches
    LeRobot's parser as a ParsingError, which it does not catch: print our line and draccus' own, no traceback."""
    if (line := _refused_camera_line(exc)) is None:
        fallback(kind, exc, tb)
        return
    print(f"{line}\nerror: {exc}", file=sys.stderr)


def _register_decoders() -> None:
    draccus.decode.register(int, _decode_int)
    draccus.decode.register(float, _decode_float)
    draccus.decode.register(int | str, _decode_int_or_str)
    draccus.decode.register(CameraConfig, _decode_camera)  # CameraConfig is only ever a dict value in LeRobot
    get_decoding_fn.cache_clear()  # decoding functions made before now hold the old ones
    if not getattr(sys.excepthook, "spectrobot", False):
        _excepthook.spectrobot = True  # type: ignore[attr-defined]
        sys.excepthook = _excepthook


_register_decoders()
