"""The tools parse their settings with draccus like LeRobot's scripts; the snippets they print paste back."""

from __future__ import annotations

import shlex
from dataclasses import dataclass, field

import draccus
import pytest
import yaml
from lerobot.cameras.configs import CameraConfig

from spectrobot_lerobot import SpectrobotCameraConfig
from spectrobot_lerobot.cli.common import CliError, cameras_snippet, config_mapping, flow, parse_config
from spectrobot_lerobot.cli.view import ViewConfig
from spectrobot_lerobot.sources import OpenDAQSourceConfig, TeensySourceConfig


def test_dotted_flags_and_one_mapping_build_the_same_camera():
    a = parse_config(ViewConfig, ["--camera.source.type=teensy", "--camera.source.port=/dev/ttyACM0",
                                  "--camera.source.channel=2", "--camera.n_fft=64", "--camera.sensor=pzt_disk"])
    b = parse_config(ViewConfig, ["--camera={source: {type: teensy, port: /dev/ttyACM0, channel: 2}, n_fft: 64, "
                                  "sensor: pzt_disk}"])
    assert a.camera == b.camera and isinstance(a.camera.source, TeensySourceConfig)
    assert a.camera.db_min == -115.0  # the preset's teensy chain
    assert parse_config(ViewConfig, []).camera == SpectrobotCameraConfig()


@pytest.mark.parametrize(("argv", "words"), [
    (["--camera.n_fft=100"], ["n_fft=100", "power of two"]),
    (["--camera.n_fft=64.5"], ["n_fft", "64.5"]),
    (["--camera.source.type=teensy"], ["source.port=''", "/dev/ttyACM0"]),
    (["--camera.source.paced=maybe"], ["paced", "maybe"]),
    (["--camera.sensor=geophone"], ["sensor='geophone'", "pzt_disk"]),
    (["--camera={sample_rate: 200000}"], ["sample_rate", "belong to the source"]),
    (["--colormap=nope"], ["colormap='nope'", "viridis"]),
])
def test_errors_are_the_configs_own_words(argv, words):
    with pytest.raises(CliError) as err:
        parse_config(ViewConfig, argv)
    for w in words:
        assert w in str(err.value)


def test_an_unknown_source_type_is_refused_by_the_parser_listing_the_types(capsys):
    with pytest.raises(SystemExit) as exit_:
        parse_config(ViewConfig, ["--camera.source.type=webcam"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "'webcam'" in err and "'teensy'" in err and "'opendaq'" in err


def test_help_shows_every_field_with_its_default_and_meaning(capsys):
    with pytest.raises(SystemExit):
        parse_config(ViewConfig, ["--help"])
    out = " ".join(capsys.readouterr().out.split())  # help lines wrap anywhere
    for text in ("--camera.n_fft int", "FFT length, a power of two", "(default: 512)", "--camera.source.type",
                 "--seconds", "gray is exactly what the policy gets"):
        assert text in out, text


def test_snippets_and_mappings_parse_back_with_lerobots_draccus():
    camera = SpectrobotCameraConfig(source=OpenDAQSourceConfig(connection="daq.nd://192.168.1.20", channel="AI0",
                                                               channel_properties={"Range": "10 V"}), n_fft=1024)
    mapping = config_mapping(camera)
    assert mapping == {"type": "spectrobot", "source": {"type": "opendaq", "connection": "daq.nd://192.168.1.20",
                                                        "channel": "AI0", "channel_properties": {"Range": "10 V"}},
                       "n_fft": 1024}
    assert yaml.safe_load(flow(mapping)) == mapping
    (arg,) = shlex.split(cameras_snippet(mapping))  # as the shell hands it to lerobot-record

    @dataclass
    class Robot:
        cameras: dict[str, CameraConfig] = field(default_factory=dict)

    robot = draccus.parse(Robot, args=[arg.replace("--robot.", "--")])
    assert robot.cameras["tactile"] == camera
    assert config_mapping(SpectrobotCameraConfig()) == {"type": "spectrobot"}


def test_a_dataset_whose_video_lost_a_frame_is_refused_naming_the_camera(tmp_path):
    import av
    import numpy as np
    from lerobot.configs.video import RGBEncoderConfig
    from lerobot.datasets import LeRobotDataset

    from spectrobot_lerobot.cli.common import check_video_frames

    features = {"observation.images.tactile": {"dtype": "video", "shape": (16, 16, 3),
                                               "names": ["height", "width", "channels"]}}
    ds = LeRobotDataset.create("local/guard", 30, features, root=tmp_path / "ds", use_videos=True,
                               rgb_encoder=RGBEncoderConfig(vcodec="h264", crf=0, pix_fmt="yuvj444p"))
    for i in range(10):
        ds.add_frame({"observation.images.tactile": np.full((16, 16, 3), 20 * i, np.uint8), "task": "t"})
    ds.save_episode()
    ds.finalize()
    check_video_frames(tmp_path / "ds")  # intact: passes
    (video,) = (tmp_path / "ds" / "videos").rglob("*.mp4")
    with av.open(str(video)) as src:  # what a dropped frame leaves: the same video one frame short
        frames = [f.to_ndarray(format="rgb24") for f in src.decode(video=0)][:-1]
    with av.open(str(video), "w") as dst:
        stream = dst.add_stream("libx264", rate=30)
        stream.width, stream.height, stream.pix_fmt = 16, 16, "yuv444p"
        for f in frames:
            dst.mux(stream.encode(av.VideoFrame.from_ndarray(f, format="rgb24")))
        dst.mux(stream.encode())
    with pytest.raises(CliError, match=r"observation.images.tactile videos hold 9 frames for 10 dataset frames"):
        check_video_frames(tmp_path / "ds")


@pytest.mark.parametrize(("module", "option"), [
    ("find", "--types"), ("view", "--camera.n_fft"), ("calibrate", "--clip"), ("report", "--confidence"),
    ("sim_dataset", "--episodes"), ("listen", "--divide"), ("render", "--sample_rate"), ("rerender", "--raw_dir"),
    ("saliency", "--band_hz"),
])
def test_every_tool_explains_itself_with_help(module, option, capsys):
    import importlib

    main = importlib.import_module(f"spectrobot_lerobot.cli.{module}").main
    with pytest.raises(SystemExit) as exit_:
        main(["--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert exit_.value.code == 0 and option in out and "(default:" in out.replace("(default ", "(default:"), out[:500]
