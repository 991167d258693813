"""spectrobot-find, run as the installed console script on the simulated source."""

from __future__ import annotations

import json
import re
import shlex

import yaml

from spectrobot_lerobot import SpectrobotCameraConfig
from spectrobot_lerobot.cli.find import main

from .conftest import run_main, run_script


def _config(snippet: str) -> SpectrobotCameraConfig:
    (arg,) = shlex.split(snippet)  # as the shell would hand it to lerobot-record
    key, _, value = arg.partition("=")
    assert key == "--robot.cameras"
    (camera,) = yaml.safe_load(value).values()
    assert camera.pop("type") == "spectrobot"
    return SpectrobotCameraConfig(**camera)


def test_find_lists_the_eight_simulated_channels_with_pasteable_snippets(capsys):
    # --source: discovery of the other backends may touch the network (openDAQ mDNS)
    text = run_script("spectrobot-find", "--source", "simulated")
    assert text.returncode == 0, text.stderr
    snippets = re.findall(r"^\s+(--robot\.cameras=.*)$", text.stdout, flags=re.M)
    assert len(snippets) == 8 and "simulated: 8 found" in text.stdout
    assert [_config(s).channel for s in snippets] == list(range(8))

    assert run_main(main, ["--source", "simulated", "--json"]) == 0
    found = json.loads(capsys.readouterr().out)
    assert found["status"] == {"simulated": "8 found"}
    assert [e["snippet"] for e in found["sources"]] == snippets


def test_an_unknown_source_is_a_usage_error_listing_the_allowed(capsys):
    assert run_main(main, ["--source", "webcam"]) == 2
    err = capsys.readouterr().err
    assert "--source 'webcam' is invalid" in err and "simulated" in err and "opendaq" in err
