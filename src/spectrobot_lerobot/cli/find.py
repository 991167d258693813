"""spectrobot-find: every tactile source this machine can reach, each with a `--robot.cameras` snippet.

LeRobot's `lerobot-find-cameras` knows only opencv and realsense; this asks every spectrobot backend
(simulated, openDAQ devices and their signals, Teensy serial ports that answer HELLO) through its `find()`.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from tqdm import tqdm

from ..sources.base import SOURCE_TYPES, source_class
from .common import CliError, cameras_snippet, make_config, run_tool, yaml_flow

PROG = "spectrobot-find"
INSTALL_HINTS = {"opendaq": "pip install 'lerobot_camera_spectrobot[opendaq]'",
                 "teensy": "pip install 'lerobot_camera_spectrobot[teensy]'"}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROG, description="List every spectrobot source this machine can reach and print, for each, a "
        "ready-to-paste --robot.cameras argument.",
        epilog="openDAQ devices outside discovery: set SPECTROBOT_OPENDAQ_CONNECTIONS=daq.nd://HOST,...; "
        "Teensy ports that are not PJRC devices: SPECTROBOT_TEENSY_PORTS=/dev/ttyUSB0,...")
    parser.add_argument("--source", action="append", metavar="KIND",
                        help=f"only these backends (repeatable); default: all of {', '.join(SOURCE_TYPES)}")
    parser.add_argument("--json", action="store_true", help="print one JSON list instead of text")
    return parser


def discover(kinds: list[str]) -> tuple[list[dict[str, Any]], dict[str, str]]:
    """(found entries, each with its `snippet`, and a status line per backend)."""
    found: list[dict[str, Any]] = []
    status: dict[str, str] = {}
    for kind in tqdm(kinds, desc="searching", unit="backend", leave=False, file=sys.stderr,
                     disable=len(kinds) < 2 or None):
        try:
            entries = source_class(kind).find()
        except ImportError as exc:
            status[kind] = f"unavailable ({exc}; {INSTALL_HINTS.get(kind, 'install its SDK')})"
            continue
        except Exception as exc:  # one backend's failure must not hide the others
            status[kind] = f"discovery failed: {exc}"
            continue
        for entry in entries:
            config = dict(entry["config"])
            try:  # a snippet must be valid as printed
                make_config({k: v for k, v in config.items() if k != "type"})
            except CliError as exc:
                entry = {**entry, "problem": str(exc)}
            found.append({**entry, "snippet": cameras_snippet(config)})
        status[kind] = f"{len(entries)} found" if entries else "nothing found"
    return found, status


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(argv)

    def body() -> int:
        kinds = args.source or list(SOURCE_TYPES)
        unknown = [k for k in kinds if k not in SOURCE_TYPES]
        if unknown:
            raise CliError(f"--source {unknown[0]!r} is invalid: allowed {', '.join(SOURCE_TYPES)}")
        found, status = discover(list(dict.fromkeys(kinds)))
        if args.json:
            print(json.dumps({"sources": found, "status": status}, indent=2, default=str))
            return 0
        for kind in status:
            print(f"{kind}: {status[kind]}")
            for entry in (e for e in found if e["source"] == kind):
                print(f"  {entry.get('name', entry['id'])}  [{entry['id']}]")
                print(f"    camera:  {yaml_flow(entry['config'])}")
                print(f"    {entry['snippet']}")
                if "problem" in entry:
                    print(f"    (this config does not validate: {entry['problem']})")
        return 0

    run_tool(PROG, body)
