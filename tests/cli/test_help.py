"""`--help` of every tool reads like LeRobot's: each option once, each with its meaning and a single default,
the mapping options explained, the source type's real default, the sensor names listed."""

from __future__ import annotations

import importlib
import re

import pytest

from spectrobot_lerobot.cli.common import parse_config
from spectrobot_lerobot.sensors import SENSORS
from spectrobot_lerobot.sources.base import source_types

TOOLS = {"view": "ViewConfig", "calibrate": "CalibrateConfig", "listen": "ListenConfig",
         "sim_dataset": "SimDatasetConfig", "rerender": "RerenderConfig", "saliency": "SaliencyConfig",
         "find": "FindConfig", "render": "RenderConfig"}
# the tools whose every field has its help here (the others' own fields are their owners')
FULL = ("view", "calibrate", "sim_dataset", "find")


def options(module: str, capsys) -> dict[str, str]:
    cls = getattr(importlib.import_module(f"spectrobot_lerobot.cli.{module}"), TOOLS[module])
    with pytest.raises(SystemExit):
        parse_config(cls, ["--help"])
    text = capsys.readouterr().out
    entries = re.split(r"\n  (?=--)", text[text.index("options:"):])[1:]
    found: dict[str, str] = {}
    for entry in entries:
        name, *rest = entry.split("\n\n")[0].split()  # a blank line ends the group
        assert name not in found, f"{module}: {name} is listed twice"
        found[name] = " ".join(rest)
    return found


@pytest.mark.parametrize("module", sorted(TOOLS))
def test_every_option_once_with_one_default_and_no_draccus_placeholder(module, capsys):
    found = options(module, capsys)
    assert found
    for name, text in found.items():
        assert text.count("(default:") <= 1, f"{module} {name}: {text}"
        assert "Config file for" not in text, f"{module} {name}: {text}"


@pytest.mark.parametrize("module", FULL)
def test_every_field_has_help(module, capsys):
    for name, text in options(module, capsys).items():
        meaning = re.sub(r"^\S+\s*", "", text.split("(default:")[0]).strip()  # drop the type
        assert meaning, f"{module} {name} has no help"


def test_the_camera_options_list_the_sensors_the_source_types_and_the_real_default(capsys):
    found = options("view", capsys)
    assert all(name in found["--camera.sensor"] for name in SENSORS)
    assert found["--camera.source.type"].endswith("(default: simulated)")
    assert all(name in found["--camera.source.type"] for name in source_types())
    assert found["--camera"].startswith("str the whole camera as one mapping")
    assert found["--camera.source"].startswith("str the whole source as one mapping")
