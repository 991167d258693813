"""A refused camera config inside LeRobot's own scripts is one line naming the setting and what is allowed,
with the hints spectrobot-view gives (source types, where a setting belongs, the nearest name); a bool
where a number belongs is refused through draccus too, not turned into 1."""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import draccus
import pytest
from lerobot.cameras.configs import CameraConfig
from lerobot.cameras.opencv import OpenCVCameraConfig
from lerobot.scripts import lerobot_eval, lerobot_record, lerobot_rollout

from spectrobot_lerobot.cli.common import CliError, parse_config
from spectrobot_lerobot.cli.view import ViewConfig
from spectrobot_lerobot.config import camera_config, source_names

BIN = Path(sys.executable).parent
RECORD = ["lerobot-record", "--robot.type=spectrobot_sim_so101", "--teleop.type=spectrobot_sim_expert",
          "--dataset.repo_id=local/x", "--dataset.root=/nonexistent/never-written", "--dataset.single_task=x",
          "--dataset.num_episodes=1", "--dataset.push_to_hub=false", "--play_sounds=false"]
TYPES = "types: opendaq, sim_world, simulated, soundcard, teensy"  # what a fresh process registers


def live(line: str) -> str:
    """`line` as this process says it: the suite registers test source types too (tests/test_sensors.py)."""
    return line.replace(TYPES, "types: " + ", ".join(sorted(source_names())))

LEROBOTS_LINE = "error: `robot.cameras.tactile`: invalid spectrobot camera (the line above says why)"

# (the camera mapping, the whole line lerobot-record prints first, after "spectrobot: invalid camera 'tactile': ")
CASES = [
    ("{type: spectrobot, n_fft: 500}",
     "n_fft=500 is invalid: it must be a power of two from 16 to 65536 (the paper uses 64 to 4096)"),
    ("{type: spectrobot, sensor: dragonfly}", "sensor='dragonfly' is invalid: allowed ['contact_microphone', "
     "'iepe_accelerometer', 'iepe_dragonfly', 'iepe_load_cell', 'mems_accelerometer', 'passive_dragonfly', "
     "'pzt_disk', 'strain_gauge']"),
    ("{type: spectrobot, source: {type: teensy}}", "source.port='' is invalid for source type 'teensy': give the "
     "Teensy's serial port, e.g. port: /dev/ttyACM0 (`spectrobot-find` lists them)"),
    ("{type: spectrobot, f_max: 20000}",
     "f_max=20000.0 is invalid: it must be in (0, 10000] Hz, the Nyquist frequency of sample_rate=20000"),
    ("{type: spectrobot, source: {type: opendq}}", f"source.type='opendq' is unknown; did you mean opendaq?; {TYPES}"),
    ("{type: spectrobot, port: /dev/ttyACM0}", "port is not a camera setting: the acquisition settings belong to the "
     "source, put `port` under `source: {type: teensy, ...}`"),
    ("{type: spectrobot, source: {type: soundcard}, sample_rate: 96000}", "sample_rate is not a camera setting: the "
     "acquisition settings belong to the source, put `sample_rate` under `source: {type: soundcard, ...}`"),
    ("{type: spectrobot, n_ftt: 512}", "n_ftt is not a camera setting; did you mean n_fft?"),
    ("{type: spectrobot, source: {type: teensy, prot: /dev/ttyACM0}}",
     "source.prot is not a setting of source type 'teensy'; did you mean port?"),
    ("{type: spectrobot, source: teensy}", "source='teensy' is invalid: give a mapping with the source's type, e.g. "
     f"source: {{type: teensy, port: /dev/ttyACM0}}; {TYPES}"),
    # bools where numbers belong: draccus alone would make each of these a 1
    ("{type: spectrobot, width: true}", "width=True is invalid: it must be a whole number, not true/false"),
    ("{type: spectrobot, decimate: true}", "decimate=True is invalid: it must be a whole number, not true/false"),
    ("{type: spectrobot, blank_level: true}", "blank_level=True is invalid: it must be a whole number, not true/false"),
    ("{type: spectrobot, f_min: false}", "f_min=False is invalid: it must be a number, not true/false"),
    ("{type: spectrobot, source: {seed: true}}",
     "source.seed=True is invalid: it must be a whole number, not true/false"),
    ("{type: spectrobot, source: {channel: true}}",
     "source.channel=True is invalid: it must be an index or a name, not true/false"),
    ("{type: spectrobot, channels: [0, true]}",
     "channels[1]=True is invalid: it must be an index or a name, not true/false"),
    ("{type: spectrobot, source: {type: soundcard, channels: true}}",
     "source.channels=True is invalid: it must be a whole number, not true/false"),
    ("{type: spectrobot, source: {type: simulated, sample_rate: true}}",
     "source.sample_rate=True is invalid: it must be a number, not true/false"),
]


def stock_parse(main, argv: list[str], monkeypatch, capsys) -> tuple[int, list[str]]:
    """Run a stock script's own main() (plugin discovery, then LeRobot's parser) on `argv`; a refused config
    exits before anything connects. Returns the exit status and the stderr lines (LeRobot's log aside)."""
    monkeypatch.setattr(sys, "argv", argv)
    with pytest.raises(SystemExit) as exit_:
        main()
    lines = [line for line in capsys.readouterr().err.splitlines() if "third-party plugin" not in line]
    return exit_.value.code, lines


@pytest.mark.parametrize(("camera", "line"), CASES, ids=[c for c, _ in CASES])
def test_lerobot_record_prints_one_line_per_refused_camera(camera, line, monkeypatch, capsys):
    code, err = stock_parse(lerobot_record.main, [*RECORD, f"--robot.cameras={{tactile: {camera}}}"], monkeypatch,
                            capsys)
    assert (code, err) == (1, [f"spectrobot: invalid camera 'tactile': {live(line)}", LEROBOTS_LINE])


def test_the_camera_is_named_as_the_robot_names_it(monkeypatch, capsys):
    cameras = "{grip: {type: spectrobot}, palm: {type: spectrobot, n_fft: 100}}"
    _, err = stock_parse(lerobot_record.main, [*RECORD, f"--robot.cameras={cameras}"], monkeypatch, capsys)
    assert err[0].startswith("spectrobot: invalid camera 'palm': n_fft=100 is invalid")


@dataclass
class Robot:
    cameras: dict[str, CameraConfig] = field(default_factory=dict)


def test_lerobot_rollout_prints_our_line_first(monkeypatch, capsys):
    """RolloutConfig's robot is optional, so LeRobot's own error is draccus' union message: ours comes first."""
    argv = ["lerobot-rollout", "--strategy.type=episodic", "--robot.type=spectrobot_sim_so101",
            "--robot.cameras={tactile: {type: spectrobot, source: {type: opendq}}}", "--policy.path=/nonexistent"]
    code, err = stock_parse(lerobot_rollout.main, argv, monkeypatch, capsys)
    assert code == 1 and err[0] == f"spectrobot: invalid camera 'tactile': source.type='opendq' is unknown; did you " \
                                   f"mean opendaq?; {live(TYPES)}"
    assert err[1].startswith("error: `robot`:") and "Traceback" not in "".join(err)


def test_a_valid_camera_and_other_camera_types_decode_as_before():
    robot = draccus.decode(Robot, {"cameras": {"top": {"type": "opencv", "index_or_path": 0, "fps": 30},
                                               "tactile": {"type": "spectrobot", "n_fft": 64,
                                                           "source": {"type": "simulated", "channel": "ch2"}}}})
    assert robot.cameras["top"] == OpenCVCameraConfig(index_or_path=0, fps=30)
    assert robot.cameras["tactile"] == camera_config({"n_fft": 64, "source": {"channel": "ch2"}})



def test_lerobots_own_configs_keep_draccus_number_decoding():
    """Bools are refused only in spectrobot configs: LeRobot's ACT declares `replace_final_stride_with_dilation:
    int = False`, and a saved policy config must load in lerobot-train, -rollout and -eval."""
    from lerobot.policies.act.configuration_act import ACTConfig

    act = draccus.decode(ACTConfig, {"replace_final_stride_with_dilation": False, "device": "cpu"})
    assert act.replace_final_stride_with_dilation == 0  # draccus makes the int field 0, as it always did
    robot = draccus.decode(Robot, {"cameras": {"top": {"type": "opencv", "index_or_path": 0, "fps": 30}}})
    assert robot.cameras["top"].fps == 30


def test_the_sim_env_camera_is_one_line_in_lerobot_eval(monkeypatch, capsys):
    """The env checks its `tactile` camera in its own __post_init__, which LeRobot's parser lets through as an
    uncaught ParsingError: the package's excepthook prints our line and draccus' instead of a traceback."""
    argv = ["lerobot-eval", "--env.type=spectrobot_shake_sort", "--env.tactile={n_fft: 500}",
            "--policy.path=/nonexistent"]
    monkeypatch.setattr(sys, "argv", argv)
    with pytest.raises(Exception) as exc:  # in-process the exception propagates; the hook formats it
        lerobot_eval.main()
    sys.excepthook(exc.type, exc.value, exc.tb)
    err = [line for line in capsys.readouterr().err.splitlines() if "third-party plugin" not in line]
    assert err == ["spectrobot: invalid camera: n_fft=500 is invalid: it must be a power of two from 16 to 65536 "
                   "(the paper uses 64 to 4096)",
                   "error: Couldn't instantiate class ShakeSortEnvConfig using the given arguments."]


INSTALLED = [  # (script, args, the first line it prints)
    ("lerobot-record", [*RECORD[1:], "--robot.cameras={tactile: {type: spectrobot, n_ftt: 512}}"],
     "spectrobot: invalid camera 'tactile': n_ftt is not a camera setting; did you mean n_fft?"),
    ("lerobot-eval", ["--env.type=spectrobot_shake_sort", "--env.tactile={width: true}", "--policy.path=/nonexistent"],
     "spectrobot: invalid camera: width=True is invalid: it must be a whole number, not true/false"),
]


def _installed(script: str, args: list[str], work: Path) -> dict:
    return {"argv": [str(BIN / script), *args], "env": {"HF_HUB_OFFLINE": "1", "PATH": str(BIN)}, "timeout": 180}


# each installed script as a process of its own, run in the session's lane (tests/conftest.py)
LANE_JOBS = {f"refused_{script}": partial(_installed, script, args) for script, args, _ in INSTALLED}


@pytest.mark.slow
@pytest.mark.parametrize(("script", "args", "first"), INSTALLED, ids=[i[0] for i in INSTALLED])
def test_the_installed_scripts_print_no_traceback(lane, script, args, first):
    done = lane[f"refused_{script}"].result()
    assert done.args == [str(BIN / script), *args]
    err = [line for line in done.stderr.splitlines() if "third-party plugin" not in line]
    assert done.returncode == 1 and err[0] == first and len(err) <= 2 and "Traceback" not in done.stderr, done.stderr


@pytest.mark.parametrize(("argv", "line"), [
    (["--camera.width=true"], "camera.width=True is invalid: it must be a whole number, not true/false"),
    (["--camera.decimate=true"], "camera.decimate=True is invalid: it must be a whole number, not true/false"),
    (["--camera.blank_level=true"], "camera.blank_level=True is invalid: it must be a whole number, not true/false"),
    (["--camera.source.seed=true"], "camera.source.seed=True is invalid: it must be a whole number, not true/false"),
    (["--camera.source.channel=true"],
     "camera.source.channel=True is invalid: it must be an index or a name, not true/false"),
    (["--camera.source.type=soundcard", "--camera.source.channels=true"],
     "camera.source.channels=True is invalid: it must be a whole number, not true/false"),
    (["--dpi=true"], "dpi=True is invalid: it must be a whole number, not true/false"),
    (["--camera={n_ftt: 512}"], "n_ftt is not a camera setting; did you mean n_fft?"),
    (["--camera={port: /dev/ttyACM0}"], "port is not a camera setting: the acquisition settings belong to the "
     "source, put `port` under `source: {type: teensy, ...}`"),
    (["--camera={source: {type: opendq}}"], f"source.type='opendq' is unknown; did you mean opendaq?; {TYPES}"),
])
def test_the_tools_give_the_same_messages(argv, line):
    with pytest.raises(CliError) as err:
        parse_config(ViewConfig, argv)
    assert str(err.value) == live(line)


def test_the_python_api_gives_the_same_messages_as_value_errors():
    with pytest.raises(ValueError) as err:
        camera_config({"width": True})
    assert str(err.value) == "Invalid spectrobot camera config: width=True is invalid: it must be a whole number, " \
                             "not true/false"
    with pytest.raises(ValueError, match="did you mean n_fft"):
        camera_config({"n_ftt": 512})
