"""Camera settings on the command line and the snippets the tools print."""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field

import draccus
import pytest
import yaml
from lerobot.cameras.configs import CameraConfig

from spectrobot_lerobot import SpectrobotCameraConfig
from spectrobot_lerobot.cli.common import CliError, add_camera_arguments, cameras_snippet, config_from_args, yaml_flow


def parse(*argv: str) -> SpectrobotCameraConfig:
    parser = argparse.ArgumentParser()
    add_camera_arguments(parser)
    return config_from_args(parser.parse_args(list(argv)))


def test_flat_fields_and_a_camera_mapping_build_the_config():
    cfg = parse("--camera", "{type: spectrobot, n_fft: 64, channel: 3, sensor: pzt_disk}", "--channel", "2",
                "--db-max", "-30", "--paced", "false", "--sample_rate", "2e4")
    assert (cfg.n_fft, cfg.channel, cfg.db_max, cfg.paced, cfg.sample_rate) == (64, 2, -30.0, False, 20_000.0)
    assert cfg.db_min == -125.0  # from the preset: flat fields override only what they name
    assert parse().spectrogram_settings() == SpectrobotCameraConfig().spectrogram_settings()
    assert parse("--f_max", "none").f_max is None and parse("--channel", "ch3").channel == "ch3"


@pytest.mark.parametrize(("argv", "words"), [
    (["--n_fft", "100"], ["n_fft=100", "power of two"]),
    (["--n_fft", "64.5"], ["n_fft='64.5'", "whole number"]),
    (["--paced", "maybe"], ["paced='maybe'", "true or false"]),
    (["--camera", "{type: opencv}"], ["type='opencv'"]),
    (["--camera", "{nfft: 64}"], ["nfft", "did you mean n_fft"]),
    (["--sensor", "geophone"], ["sensor='geophone'", "pzt_disk"]),
])
def test_errors_are_the_configs_own_words(argv, words):
    with pytest.raises(CliError) as err:
        parse(*argv)
    for w in words:
        assert w in str(err.value)


def test_snippets_parse_back_with_yaml_and_with_lerobots_draccus():
    config = {"type": "spectrobot", "source": "opendaq", "connection": "daq.nd://192.168.1.20", "channel": "AI0",
              "sample_rate": 20000.0, "channel_properties": {"Range": "10 V"}, "port": "/dev/ttyACM0"}
    assert yaml.safe_load(yaml_flow(config)) == config
    snippet = cameras_snippet(config)
    assert snippet.startswith('--robot.cameras="{tactile: {type: spectrobot, source: opendaq, connection: '
                              "'daq.nd://192.168.1.20'")

    @dataclass
    class Robot:
        cameras: dict[str, CameraConfig] = field(default_factory=dict)

    robot = draccus.parse(Robot, args=["--cameras=" + yaml_flow({"tactile": {**config, "source": "simulated",
                                                                           "channel": 1}})])
    cam = robot.cameras["tactile"]
    assert isinstance(cam, SpectrobotCameraConfig) and cam.channel == 1 and cam.channel_properties == {"Range": "10 V"}
