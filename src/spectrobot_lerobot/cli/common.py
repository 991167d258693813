"""What the console scripts share: draccus parsing (as LeRobot's scripts parse theirs), camera snippets,
error exits.

A tool's settings are a dataclass; camera-taking tools hold a `camera: SpectrobotCameraConfig` field, given
like any LeRobot config: `--camera.n_fft=64 --camera.source.type=teensy --camera.source.port=/dev/ttyACM0`
or as one mapping `--camera="{source: {type: teensy, port: /dev/ttyACM0}, n_fft: 64}"`. `--help` lists
every field with its default and meaning. Everything is validated by the configs themselves, so the
messages are the configs' own.
"""

from __future__ import annotations

import dataclasses
import shlex
import sys
from collections.abc import Callable, Mapping
from typing import Any, NoReturn

import draccus
import yaml

from ..config import SpectrobotCameraConfig, config_error_message
from ..errors import DeviceNotConnectedError, SourceConfigError, StreamFormatError


class CliError(Exception):
    """A usage error: printed as `PROG: error: ...`, exit status 2."""


def parse_config(cls: type, argv: list[str] | None) -> Any:
    """`cls` parsed from the command line with draccus; an invalid value becomes a CliError carrying the
    config's own message (draccus wraps it in a ParsingError)."""
    try:
        return draccus.parse(cls, args=argv)
    except (draccus.utils.ParsingError, ValueError, TypeError) as exc:
        raise CliError(config_error_message(exc)) from None


# ---- snippets ----------------------------------------------------------------------------------
def flow(value: Any) -> str:
    """`value` as one line of YAML flow style, the way `--robot.cameras` is written."""
    return yaml.safe_dump(value, default_flow_style=True, sort_keys=False, width=1 << 16).strip()


def cameras_snippet(config: Mapping[str, Any], name: str = "tactile") -> str:
    """A ready-to-paste `--robot.cameras=...` argument for one camera config mapping."""
    return "--robot.cameras=" + shlex.quote(flow({name: dict(config)}))


def config_mapping(config: SpectrobotCameraConfig) -> dict[str, Any]:
    """The camera config as the shortest mapping that makes it again: `type` first, then the fields (and
    source fields) that differ from their defaults; the source keeps its type and required fields."""
    encoded = draccus.encode(config)
    base = draccus.encode(SpectrobotCameraConfig(source=_fresh_source(config)))
    out: dict[str, Any] = {"type": "spectrobot"}
    source = {"type": config.source.type}
    for key, value in encoded["source"].items():
        if key != "type" and (value != base["source"].get(key) or key in _required(config.source)):
            source[key] = value
    if source != {"type": "simulated"}:
        out["source"] = source
    for key, value in encoded.items():
        if key not in ("type", "source") and value != base.get(key):
            out[key] = value
    return out


def _fresh_source(config: SpectrobotCameraConfig) -> Any:
    """A source config of the same type with only its identifying fields copied (the defaults' baseline)."""
    cls = type(config.source)
    kept = {name: getattr(config.source, name) for name in _required(config.source)}
    return cls(**kept)


def _required(source: Any) -> tuple[str, ...]:
    """Fields a source cannot do without (the address of its device)."""
    names = {f.name for f in dataclasses.fields(source)}
    return tuple(n for n in ("connection", "port", "device", "world") if n in names)


# ---- running a tool ----------------------------------------------------------------------------
# ---- written datasets ---------------------------------------------------------------------------
def check_video_frames(root: Any) -> None:
    """Every video of a written LeRobot dataset holds exactly one frame per dataset frame. LeRobot's streaming
    encoder drops frames (with a warning) when it falls behind; a dropped frame would shift every later image
    of its file against the parquet rows, so a dataset written that way is refused, naming the camera."""
    import json
    from pathlib import Path

    import av

    root = Path(root)
    info = json.loads((root / "meta" / "info.json").read_text())
    for key, feature in info["features"].items():
        if feature.get("dtype") != "video":
            continue
        frames = 0
        for path in sorted((root / "videos" / key).rglob("*.mp4")):
            with av.open(str(path)) as container:
                frames += container.streams.video[0].frames
        if frames != info["total_frames"]:
            raise CliError(f"{root}: the {key} videos hold {frames} frames for {info['total_frames']} dataset "
                           "frames (LeRobot's video encoder dropped some); write the dataset again")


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
