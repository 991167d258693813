"""What the console scripts share: draccus parsing (as LeRobot's scripts parse theirs), camera snippets,
error exits.

A tool's settings are a dataclass; camera-taking tools hold a `camera: SpectrobotCameraConfig` field, given
like any LeRobot config: `--camera.n_fft=64 --camera.source.type=teensy --camera.source.port=/dev/ttyACM0`
or as one mapping `--camera="{source: {type: teensy, port: /dev/ttyACM0}, n_fft: 64}"`. `--help` lists
every field with its default and meaning. Everything is validated by the configs themselves, so the
messages are the configs' own.
"""

from __future__ import annotations

import os
import shlex
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

import draccus
import yaml
from draccus.argparsing import ArgumentParser

from .. import sim  # noqa: F401  (registers source type sim_world: every tool takes and lists the same types)
from ..config import SpectrobotCameraConfig, config_error_message, strict_numbers
from ..errors import DeviceNotConnectedError, SourceConfigError, StreamFormatError
from ..sources.base import SourceConfig


@dataclass
class DatasetRef:
    """A LeRobot dataset a tool reads, named as the stock scripts' --dataset.root and --dataset.repo_id."""

    root: Path | None = None  # the dataset's folder (its --dataset.root)
    repo_id: str = "local/dataset"  # its name (a local dataset is found by root; the name is only a label)


class CliError(Exception):
    """A usage error: printed as `PROG: error: ...`, exit status 2."""


DEBUG_ENV = "SPECTROBOT_DEBUG"
_debug = False


def take_debug(argv: list[str]) -> list[str]:
    """`argv` without `--debug[=true|false]`, which asks for the traceback of an error (as SPECTROBOT_DEBUG=1)."""
    global _debug
    _debug = False
    kept = []
    for arg in argv:
        name, _, value = arg.partition("=")
        if name == "--debug":
            _debug = value.lower() not in ("false", "0", "no")
        else:
            kept.append(arg)
    return kept


def debugging() -> bool:
    return _debug or os.environ.get(DEBUG_ENV, "").lower() not in ("", "0", "false", "no")


def parse_config(cls: type, argv: list[str] | None) -> Any:
    """`cls` parsed from the command line with draccus; an invalid value becomes a CliError carrying the
    config's own message (draccus wraps it in a ParsingError)."""
    argv = take_debug(list(sys.argv[1:] if argv is None else argv))
    try:
        return tool_parser(cls).parse_args(argv)
    except (draccus.utils.ParsingError, ValueError, TypeError) as exc:
        raise CliError(config_error_message(exc)) from None


# ---- help -------------------------------------------------------------------------------------
WHOLE = {"camera": "the whole camera as one mapping, e.g. \"{n_fft: 64, source: {type: teensy, port: /dev/ttyACM0}}\"",
         "source": "the whole source as one mapping, e.g. \"{type: teensy, port: /dev/ttyACM0}\""}


class ToolParser(ArgumentParser):
    """draccus' parser, decoding with bools refused where numbers belong (as the camera config refuses them)."""

    def _postprocessing(self, parsed_args: Any) -> Any:
        with strict_numbers():
            return super()._postprocessing(parsed_args)


def tool_parser(cls: type) -> ArgumentParser:
    """draccus' parser for `cls`, its help tidied to read like LeRobot's: each option once, the mapping
    options explained, the source type's real default, each source's group titled by its type."""
    from ..sources.base import source_types

    parser = ToolParser(config_class=cls)
    seen: set[tuple[str, ...]] = set()
    for group in parser.parser._action_groups:
        for action in list(group._group_actions):
            key = tuple(action.option_strings)
            if key in seen:  # a choice field is wrapped twice: once as the choice, once as its dataclass
                group._group_actions.remove(action)
                continue
            seen.add(key)
            name = key[0].removeprefix("--") if key else ""
            if (action.help or "").startswith("Config file for "):
                last = name.rsplit(".", 1)[-1]
                action.help = WHOLE.get(last, f"all of {last}'s settings as one mapping")
            elif "(default: " in (action.help or ""):  # the field's own words say it better than the value
                action.help += "%(default).0s"  # a zero-width use of the default: argparse adds no second one
            elif name.endswith("source.type"):
                action.help = "the source's backend; each takes its own settings, listed under its type below"
                action.default = SourceConfig.default_choice_name()
    names = {c.__name__: t for t, c in source_types().items()}
    for group in parser.parser._action_groups:
        kind = (group.title or "").split(" ", 1)[0]
        if kind in names:
            group.title = f"source: {{type: {names[kind]}}}"
            group.description = (source_types()[names[kind]].__doc__ or "").strip().splitlines()[0]
        elif kind == SourceConfig.__name__:
            group.title = "source"
            group.description = "where the samples come from; the default is the simulated sensor"
    return parser


# ---- snippets ----------------------------------------------------------------------------------
def flow(value: Any) -> str:
    """`value` as one line of YAML flow style, the way `--robot.cameras` is written."""
    return yaml.safe_dump(value, default_flow_style=True, sort_keys=False, width=1 << 16).strip()


def cameras_snippet(config: Mapping[str, Any], name: str = "tactile") -> str:
    """A ready-to-paste `--robot.cameras=...` argument for one camera config mapping."""
    text = flow({name: dict(config)})
    # YAML quotes strings with ' : double quotes keep them readable where the shell would expand nothing
    return "--robot.cameras=" + (f'"{text}"' if not set(text) & set('"$`\\!') else shlex.quote(text))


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


def _fresh_source(config: SpectrobotCameraConfig) -> SourceConfig:
    """A source config of the same type with only its identifying fields copied (the defaults' baseline)."""
    cls = type(config.source)
    kept = {name: getattr(config.source, name) for name in _required(config.source)}
    return cls(**kept)


def _required(source: SourceConfig) -> tuple[str, ...]:
    """Fields a source cannot do without (the address of its device, which its config names)."""
    return () if source.address_field is None else (source.address_field,)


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
    """Run a tool's body; usage errors exit 2, device and file errors 1, each as one `prog: error: ...` line
    (the traceback too with `--debug` or SPECTROBOT_DEBUG=1)."""
    from ..sidecar import SidecarError

    try:
        code = body() or 0
    except CliError as exc:
        code = _fail(prog, exc, 2)
    except (DeviceNotConnectedError, SourceConfigError, StreamFormatError, TimeoutError, OSError,
            SidecarError) as exc:
        code = _fail(prog, exc, 1)
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        code = 130
    except Exception as exc:  # anything else (a device library's own error, a bug): still one line
        code = _fail(prog, exc, 1, f"{type(exc).__name__}: ")
    sys.exit(code)


def _fail(prog: str, exc: BaseException, code: int, prefix: str = "") -> int:
    if debugging():
        import traceback

        traceback.print_exception(exc, file=sys.stderr)
    text = " ".join(str(exc).split()) or type(exc).__name__  # one line, whatever the message holds
    hint = "" if not prefix or debugging() else f" (--debug or {DEBUG_ENV}=1 for the traceback)"
    print(f"{prog}: error: {prefix}{text}{hint}", file=sys.stderr)
    return code
