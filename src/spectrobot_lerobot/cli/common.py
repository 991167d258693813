"""What the console scripts share: camera settings on the command line, config snippets, error exits.

Camera settings are the fields of `SpectrobotCameraConfig`, flat (`--n_fft 64 --channel 2`) and/or as one
LeRobot-style mapping (`--camera "{type: spectrobot, n_fft: 64}"`); flat fields win. Everything is
validated by the config itself, so the messages are the config's own.
"""

from __future__ import annotations

import argparse
import dataclasses
import difflib
import re
import sys
import types
import typing
from collections.abc import Callable, Mapping
from typing import Any, NoReturn

import yaml

from ..config import SpectrobotCameraConfig
from ..errors import DeviceNotConnectedError, SourceConfigError, StreamFormatError

CAMERA_TYPE = "spectrobot"
_HINTS = typing.get_type_hints(SpectrobotCameraConfig)
CAMERA_FIELDS: dict[str, Any] = {f.name: _HINTS[f.name] for f in dataclasses.fields(SpectrobotCameraConfig)}
_TRUE, _FALSE = {"true", "yes", "on", "1"}, {"false", "no", "off", "0"}
_NONE = {"none", "null", "~", ""}


class CliError(Exception):
    """A usage error: printed as `PROG: error: ...`, exit status 2."""


# ---- camera settings ---------------------------------------------------------------------------
def _members(hint: Any) -> tuple[Any, ...]:
    if isinstance(hint, types.UnionType) or typing.get_origin(hint) is typing.Union:
        return typing.get_args(hint)
    return (hint,)


def parse_field(name: str, value: Any) -> Any:
    """A command-line text (or a YAML scalar that stayed a string) as the field's type."""
    if not isinstance(value, str):
        return value
    members = _members(CAMERA_FIELDS[name])
    text = value.strip()
    if type(None) in members and text.lower() in _NONE:
        return None
    if typing.get_origin(members[0]) is dict or members[0] is dict:
        loaded = yaml.safe_load(text) if text else {}
        if not isinstance(loaded, dict):
            raise CliError(f"{name}={value!r} is invalid: give a mapping, e.g. \"{{Range: '10 V'}}\"")
        return loaded
    if bool in members:
        if text.lower() in _TRUE | _FALSE:
            return text.lower() in _TRUE
        raise CliError(f"{name}={value!r} is invalid: give true or false")
    if int in members and re.fullmatch(r"[+-]?\d+", text):
        return int(text)
    if float in members:
        try:
            return float(text)
        except ValueError:
            pass
    if str in members:
        return value
    kind = "a whole number" if int in members else "a number"
    raise CliError(f"{name}={value!r} is invalid: give {kind}")


def add_camera_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group(
        "camera settings", "the fields of the camera config {type: spectrobot, ...} (README: Configuration "
        "reference); flat fields override --camera")
    group.add_argument("--camera", metavar="MAPPING", default=argparse.SUPPRESS,
                       help="the whole camera config as in --robot.cameras, e.g. \"{type: spectrobot, n_fft: 64}\"")
    for name, hint in CAMERA_FIELDS.items():
        flags = [f"--{name}"] + ([f"--{name.replace('_', '-')}"] if "_" in name else [])
        group.add_argument(*flags, dest=f"camera.{name}", metavar=_metavar(hint), default=argparse.SUPPRESS)


def _metavar(hint: Any) -> str:
    members = _members(hint)
    if bool in members:
        return "BOOL"
    if int in members and str in members:
        return "INDEX|NAME"
    if int in members:
        return "INT"
    if float in members:
        return "FLOAT"
    if typing.get_origin(members[0]) is dict:
        return "MAPPING"
    return "TEXT"


def camera_values(args: argparse.Namespace) -> dict[str, Any]:
    """The camera fields given on the command line (--camera first, flat fields on top)."""
    values: dict[str, Any] = {}
    if hasattr(args, "camera"):
        loaded = yaml.safe_load(args.camera) if args.camera.strip() else {}
        if not isinstance(loaded, dict):
            raise CliError(f"--camera {args.camera!r} is invalid: give a mapping, e.g. \"{{type: spectrobot, "
                           "n_fft: 64}\"")
        kind = loaded.pop("type", CAMERA_TYPE)
        if kind != CAMERA_TYPE:
            raise CliError(f"--camera type={kind!r} is invalid: these tools handle type: {CAMERA_TYPE}")
        values.update(loaded)
    for key, value in vars(args).items():
        if key.startswith("camera."):
            values[key.removeprefix("camera.")] = value
    return values


def make_config(values: Mapping[str, Any]) -> SpectrobotCameraConfig:
    """A validated camera config; unknown fields and invalid values raise CliError with the config's words."""
    unknown = [k for k in values if k not in CAMERA_FIELDS]
    if unknown:
        hints = [m for k in unknown for m in difflib.get_close_matches(str(k), CAMERA_FIELDS, n=1)]
        extra = f" (did you mean {', '.join(hints)}?)" if hints else ""
        raise CliError(f"unknown camera setting(s) {unknown}{extra}; allowed: {', '.join(CAMERA_FIELDS)}")
    try:
        return SpectrobotCameraConfig(**{k: parse_field(k, v) for k, v in values.items()})
    except ValueError as exc:
        raise CliError(str(exc)) from None


def config_from_args(args: argparse.Namespace, **defaults: Any) -> SpectrobotCameraConfig:
    """The camera config the command line describes; `defaults` apply to fields it does not give."""
    return make_config({**defaults, **camera_values(args)})


# ---- snippets ----------------------------------------------------------------------------------
_BARE = re.compile(r"[A-Za-z0-9_./][A-Za-z0-9_./+-]*")


def yaml_flow(value: Any) -> str:
    """`value` as a one-line YAML flow value, the way `--robot.cameras` is written."""
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{yaml_flow(str(k))}: {yaml_flow(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(yaml_flow(v) for v in value) + "]"
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return str(int(value)) if value.is_integer() and abs(value) < 1e15 else repr(value)
    if isinstance(value, int):
        return str(value)
    text = str(value)
    if _BARE.fullmatch(text) and yaml.safe_load(text) == text:
        return text
    return "'" + text.replace("'", "''") + "'"


def shell_word(text: str) -> str:
    """`text` quoted for a POSIX shell, double quotes where they are safe (as LeRobot's docs write it)."""
    if not re.search(r'["$`\\!]', text):
        return f'"{text}"'
    return "'" + text.replace("'", "'\"'\"'") + "'"


def cameras_snippet(config: Mapping[str, Any], name: str = "tactile") -> str:
    """A ready-to-paste `--robot.cameras=...` argument for one camera config mapping."""
    return "--robot.cameras=" + shell_word(yaml_flow({name: dict(config)}))


def config_mapping(config: SpectrobotCameraConfig, keep: tuple[str, ...] = ()) -> dict[str, Any]:
    """The fields of `config` that differ from `{type: spectrobot}` (plus `keep`), type first."""
    base = SpectrobotCameraConfig()
    out: dict[str, Any] = {"type": CAMERA_TYPE}
    for name in CAMERA_FIELDS:
        value = getattr(config, name)
        if name in keep or value != getattr(base, name):
            out[name] = value
    return out


# ---- running a tool ----------------------------------------------------------------------------
def run_tool(prog: str, body: Callable[[], int | None]) -> NoReturn:
    """Run a tool's body; usage errors exit 2, device errors 1, each as one `prog: error: ...` line."""
    try:
        code = body() or 0
    except CliError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        code = 2
    except (DeviceNotConnectedError, SourceConfigError, StreamFormatError, TimeoutError, OSError) as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        code = 1
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        code = 130
    sys.exit(code)
