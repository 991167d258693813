"""spectrobot-find: every tactile source this machine can reach, each with a `--robot.cameras` snippet.

LeRobot's `lerobot-find-cameras` knows only opencv and realsense (it cannot list plugin cameras); this asks
every spectrobot source type (simulated, openDAQ devices and their signals, Teensy serial ports that answer
HELLO, ...) through its `find()`. Real devices come first; simulators (the simulated source, openDAQ's
built-in reference devices) are marked and listed after them.

    spectrobot-find                                 # every source type
    spectrobot-find --types='[teensy, opendaq]' --json=true
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass, field
from typing import Any

from tqdm import tqdm

from ..camera import found_camera
from ..config import camera_config, source_names
from ..errors import SourceSdkMissingError
from ..sources.base import source_types
from .common import cameras_snippet, flow, parse_config, run_tool

PROG = "spectrobot-find"
NOT_LISTED = ("sim_world",)  # found through its robot, not on this machine


@dataclass
class FindConfig:
    # source types to ask, e.g. [teensy, soundcard]; empty: all but sim_world (the simulated robot's own)
    types: list[str] = field(default_factory=list)
    json: bool = False  # print one JSON document instead of text

    def __post_init__(self) -> None:
        known = source_names()
        unknown = [t for t in self.types if t not in known]
        if unknown:
            raise ValueError(f"types={unknown} is invalid: allowed {', '.join(known)}")


def is_simulator(entry: dict[str, Any]) -> bool:
    """The simulated source, and openDAQ's built-in reference devices (daqref://, 1000 S/s sines)."""
    return bool(entry.get("simulator")) or str(entry.get("connection", "")).startswith("daqref://")


def discover(kinds: list[str]) -> tuple[list[dict[str, Any]], dict[str, str]]:
    """(found entries, each with its `snippet`, real devices before simulators; a status line per type)."""
    found: list[dict[str, Any]] = []
    status: dict[str, str] = {}
    configs = source_types()
    for kind in tqdm(kinds, desc="searching", unit="source type", leave=False, file=sys.stderr,
                     disable=len(kinds) < 2 or None):
        try:
            entries = [found_camera(kind, entry) for entry in configs[kind].source_class().find()]
        except SourceSdkMissingError as exc:  # its message says what to install (the config's install_hint)
            status[kind] = f"unavailable ({exc})"
            continue
        except Exception as exc:  # one backend's failure must not hide the others
            status[kind] = f"discovery failed: {type(exc).__name__}: {exc}"
            continue
        for entry in entries:
            try:  # a snippet must be valid as printed
                camera_config(entry["config"])
            except ValueError as exc:
                entry = {**entry, "problem": str(exc)}
            found.append({**entry, "simulator": is_simulator(entry), "snippet": cameras_snippet(entry["config"])})
        simulators = sum(is_simulator(e) for e in entries)
        status[kind] = (f"{len(entries)} found" + (f" ({simulators} simulated)" if simulators else "")
                        if entries else f"nothing found: {configs[kind].nothing_found}")
    found.sort(key=lambda e: e["simulator"])  # stable: real devices first, each type in its order
    return found, status


def main(argv: list[str] | None = None) -> None:
    def body() -> int:
        cfg = parse_config(FindConfig, argv)
        kinds = cfg.types or [k for k in source_names() if k not in NOT_LISTED]
        found, status = discover(list(dict.fromkeys(kinds)))
        if cfg.json:
            print(json.dumps({"sources": found, "status": status}, indent=2, default=str))
            return 0
        for kind, line in status.items():
            print(f"{kind}: {line}")
        for title, simulated in (("devices", False), ("simulators", True)):
            entries = [e for e in found if e["simulator"] == simulated]
            if entries:
                print(f"\n{title}:")
            for entry in entries:
                print(f"  {entry.get('name', entry['id'])}  [{entry['id']}]" + ("  (simulator)" if simulated else ""))
                print(f"    camera:  {flow(entry['config'])}")
                print(f"    {entry['snippet']}")
                if "problem" in entry:
                    print(f"    (this config does not validate: {entry['problem']})")
        if not found:
            print("\nnothing to plug in found; check the cable, the device's power and the extras installed")
        return 0

    run_tool(PROG, body)
