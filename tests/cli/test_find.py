"""spectrobot-find, run as the installed console script on the simulated source."""

from __future__ import annotations

import json
import re
import shlex

import yaml

from spectrobot_lerobot.cli.find import is_simulator, main
from spectrobot_lerobot.config import camera_config

from .conftest import run_main, run_script


def _config(snippet: str):
    (arg,) = shlex.split(snippet)  # as the shell would hand it to lerobot-record
    key, _, value = arg.partition("=")
    assert key == "--robot.cameras"
    (camera,) = yaml.safe_load(value).values()
    return camera_config(camera)


def test_find_lists_the_eight_simulated_channels_with_pasteable_snippets(capsys):
    # --types: discovery of the other backends may touch the network (openDAQ mDNS)
    text = run_script("spectrobot-find", "--types=[simulated]")
    assert text.returncode == 0, text.stderr
    snippets = re.findall(r"^\s+(--robot\.cameras=.*)$", text.stdout, flags=re.M)
    assert len(snippets) == 8 and "simulated: 8 found (8 simulated)" in text.stdout
    assert "simulators:" in text.stdout and "devices:" not in text.stdout
    assert [_config(s).source.channel for s in snippets] == list(range(8))

    assert run_main(main, ["--types=[simulated]", "--json=true"]) == 0
    found = json.loads(capsys.readouterr().out)
    assert found["status"] == {"simulated": "8 found (8 simulated)"}
    assert [e["snippet"] for e in found["sources"]] == snippets


def test_openDAQ_reference_devices_count_as_simulators():
    assert is_simulator({"connection": "daqref://device0"}) and not is_simulator({"connection": "daq.nd://10.0.0.2"})


def test_an_unknown_source_type_is_a_usage_error_listing_the_allowed(capsys):
    assert run_main(main, ["--types=[webcam]"]) == 2
    err = capsys.readouterr().err
    assert "types=['webcam'] is invalid" in err and "simulated" in err and "opendaq" in err


def test_snippets_quote_as_a_person_would_and_paste_back():
    from spectrobot_lerobot.cli.common import cameras_snippet

    camera = {"type": "spectrobot", "source": {"type": "opendaq", "connection": "daqref://device0", "channel": "AI0"}}
    snippet = cameras_snippet(camera)
    assert snippet == ("--robot.cameras=\"{tactile: {type: spectrobot, source: {type: opendaq, connection: "
                       "'daqref://device0', channel: AI0}}}\"")
    assert _config(snippet) == camera_config(camera)
    risky = {"type": "spectrobot", "source": {"type": "soundcard", "device": "USB $HOME"}}
    assert _config(cameras_snippet(risky)).source.device == "USB $HOME"  # nothing the shell would expand


def test_a_type_that_finds_nothing_says_why(monkeypatch):
    from spectrobot_lerobot.cli import find
    from spectrobot_lerobot.sources.teensy import TeensySource

    monkeypatch.setattr(TeensySource, "find", classmethod(lambda cls: []))
    _, status = find.discover(["teensy"])
    assert status["teensy"].startswith("nothing found: no serial port answered the Teensy's HELLO")
    assert "SPECTROBOT_TEENSY_PORTS" in status["teensy"]
