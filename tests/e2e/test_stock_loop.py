"""The whole stock LeRobot loop on the simulated shake-sort world, through the real console scripts:
examples/sim_workflow.sh runs lerobot-record -> lerobot-train (ACT) -> lerobot-rollout -> lerobot-eval
(2 short episodes, 3 train steps, 1 rollout and 1 eval episode), on the venv's LeRobot 0.6.1 and again
(1 episode) on LeRobot 0.7.x (scripts/lerobot07.sh's overlay). No LeRobot code is changed."""

from __future__ import annotations

import json
import runpy
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from cli.conftest import run_in_process

from spectrobot_lerobot.episodes import read_episodes

SCRIPT = Path(__file__).parents[2] / "examples" / "sim_workflow.sh"
RESET_FRAMES = 31  # the script's --dataset.reset_time_s=1 at 30 fps, and the step that ends it


@dataclass(frozen=True)
class Run:
    """A finished examples/sim_workflow.sh run (tests/conftest.py runs it once per LeRobot version, as a
    process of its own, in the lane)."""

    work: Path
    lerobot: str  # the LeRobot version that ran it
    episodes: int  # recorded


@pytest.fixture(scope="module", params=["stock_loop", "stock_loop_lerobot07"], ids=["lerobot06", "lerobot07"])
def run(request: pytest.FixtureRequest) -> Run:
    work = request.getfixturevalue(request.param)
    version = "lerobot07" if request.param.endswith("lerobot07") else "lerobot06"
    job = request.getfixturevalue("lane")[request.param]  # its environment is the one the scripts ran in
    lerobot = subprocess.run([sys.executable, "-c", "import importlib.metadata as m; print(m.version('lerobot'))"],
                             env=job.env, capture_output=True, text=True, check=True).stdout.strip()
    assert lerobot.startswith({"lerobot06": "0.6.", "lerobot07": "0.7."}[version]), lerobot
    return Run(work, lerobot, int(job.env["EPISODES"]))


@pytest.fixture(scope="module")
def workdir(stock_loop: Path) -> Path:
    """The LeRobot 0.6.1 run's folder, for what only our own tools read."""
    return stock_loop


@pytest.mark.slow
@pytest.mark.timeout(660)
def test_record_writes_tactile_video_and_labels(run: Run):
    from lerobot.datasets import LeRobotDataset

    workdir = run.work
    root = workdir / "dataset"
    info = json.loads((root / "meta" / "info.json").read_text())
    tactile = info["features"]["observation.images.tactile"]
    assert tactile["dtype"] == "video" and tactile["shape"] == [224, 224, 3] and info["fps"] == 30
    assert tactile["info"]["video.fps"] == 30
    assert info["features"]["observation.state"]["shape"] == [6]
    assert info["total_episodes"] == run.episodes
    labels = read_episodes([workdir / "record_labels.jsonl"])
    assert [e.episode for e in labels] == list(range(run.episodes)) and all(e.success for e in labels)  # sorted
    ds = LeRobotDataset("local/shake_sort", root=root)
    # every control step of an episode is a frame, whatever rate a busy host let the loop keep (13 s at 30 fps
    # is 390; LeRobot's loop records fewer when it runs slow, 17-28 Hz beside the suite): the robot counts the
    # steps on each box, which go on through the reset (1 s) that follows every episode but the last
    lengths = [int(n) for n in ds.meta.episodes["length"]]
    reset = [RESET_FRAMES] * (run.episodes - 1) + [0]
    assert all(n <= e.steps <= n + r for n, e, r in zip(lengths, labels, reset, strict=True)), (lengths, labels)
    assert min(lengths) > 100 and sum(lengths) == info["total_frames"]  # the loop ran through each episode
    frame = ds[int(ds.meta.episodes["dataset_to_index"][0]) - 30]["observation.images.tactile"].numpy()
    grey = np.round(frame * 255)
    assert np.allclose(grey[0], grey[1], atol=3) and grey.max() > 60 and (grey[0].max(axis=0) > 0).all()


@pytest.mark.slow
@pytest.mark.timeout(660)
def test_the_main_jobs_class_figure_draws_from_the_recording(workdir: Path):
    # scripts/demo.sh's last step (examples/shake_sort_classes.py), on this recording: 2 episodes = 2 classes;
    # the script run as __main__ in this process (its imports are the suite's own)
    script = SCRIPT.parent / "shake_sort_classes.py"
    out = run_in_process(lambda: runpy.run_path(str(script), run_name="__main__"), "--root", str(workdir / "dataset"),
                         "--labels", str(workdir / "record_labels.jsonl"), "--out", str(workdir / "classes.png"),
                         argv0=str(script))
    assert out.returncode == 0, out.stderr[-3000:]
    recorded = [line for line in out.stdout.splitlines() if ": episode " in line]
    assert len(recorded) == 2 and out.stdout.count("not recorded") == 2, out.stdout
    assert all("grey mean" in line and "max 0" not in line for line in recorded)  # a shake, not a blank frame
    from PIL import Image

    assert Image.open(workdir / "classes.png").size[0] > 1000


@pytest.mark.slow
@pytest.mark.timeout(660)
def test_train_rollout_and_eval_outputs(run: Run):
    workdir = run.work
    # read as saved: this process runs LeRobot 0.6.1, whose ACTConfig refuses 0.7's new fields (the rollout
    # and the eval below loaded the policy with the LeRobot that trained it)
    config = json.loads((workdir / "train" / "checkpoints" / "last" / "pretrained_model" / "config.json").read_text())
    assert config["type"] == "act" and "observation.images.tactile" in config["input_features"]
    info = json.loads((workdir / "rollout_dataset" / "meta" / "info.json").read_text())
    assert info["total_episodes"] == 1 and "observation.images.tactile" in info["features"]
    rollout = read_episodes([workdir / "rollout"])
    assert [e.episode for e in rollout] == [0]  # no phantom box from the start-up or the return home
    result = json.loads((workdir / "eval" / "eval_info.json").read_text())
    assert result["overall"]["n_episodes"] == 1 and "pc_success" in result["overall"]
    labels = read_episodes([workdir / "eval"])
    assert len(labels) == 1 and labels[0].chosen is None and not labels[0].success  # 3 steps learn nothing
    assert (labels[0].episode, labels[0].seed) == (1000, 1000)  # held out: the dataset holds episodes 0, 1
    saved = json.loads((workdir / "train" / "checkpoints" / "last" / "pretrained_model" / "train_config.json")
                       .read_text())
    assert saved["dataset"]["root"] == str(workdir / "dataset"), run.lerobot  # trained on this run's recording
    from spectrobot_lerobot.cli.report import build_report

    assert build_report([str(workdir / "eval")])["eval_info_checks"][0]["agrees"]


@pytest.mark.slow
@pytest.mark.timeout(660)
def test_sim_dataset_writes_what_lerobot_record_writes(run: Run, tmp_path: Path):
    recorded = json.loads((run.work / "dataset" / "meta" / "info.json").read_text())
    root = tmp_path / "sim"
    from spectrobot_lerobot.cli.sim_dataset import main  # its installed script runs in tests/cli/test_sim_dataset.py

    out = run_in_process(main, f"--root={root}", "--episodes=1", "--episode_time_s=1", "--jobs=1", "--progress=false")
    assert out.returncode == 0, out.stderr[-3000:]
    generated = json.loads((root / "meta" / "info.json").read_text())
    for info in (recorded, generated):
        for feature in info["features"].values():
            feature.get("info", {}).clear()  # the codec settings differ on purpose (lossless here)
    assert generated["features"] == recorded["features"]
    assert (generated["fps"], generated["robot_type"]) == (recorded["fps"], recorded["robot_type"])
