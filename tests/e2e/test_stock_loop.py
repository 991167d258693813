"""The whole stock LeRobot loop on the simulated shake-sort world, through the real console scripts:
examples/sim_workflow.sh runs lerobot-record -> lerobot-train (ACT) -> lerobot-rollout -> lerobot-eval
(2 short episodes, 3 train steps, 1 rollout and 1 eval episode). No LeRobot code is changed."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from spectrobot_lerobot.episodes import read_episodes

SCRIPT = Path(__file__).parents[2] / "examples" / "sim_workflow.sh"


@pytest.fixture(scope="module")
def workdir(tmp_path_factory) -> Path:
    work = tmp_path_factory.mktemp("stock_loop")
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}", "HF_HUB_OFFLINE": "1",
           "HF_HOME": str(work / "hf"), "EPISODES": "2", "STEPS": "3", "BATCH": "2", "CHUNK": "10",
           "ROLLOUT_EPISODES": "1", "ROLLOUT_S": "2", "EVAL_EPISODES": "1", "EVAL_STEPS": "20"}
    out = subprocess.run(["bash", str(SCRIPT), str(work)], env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, f"sim_workflow.sh failed:\n{out.stdout[-3000:]}\n{out.stderr[-8000:]}"
    return work


@pytest.mark.slow
@pytest.mark.timeout(660)
def test_record_writes_tactile_video_and_labels(workdir: Path):
    from lerobot.datasets import LeRobotDataset

    root = workdir / "dataset"
    info = json.loads((root / "meta" / "info.json").read_text())
    tactile = info["features"]["observation.images.tactile"]
    assert tactile["dtype"] == "video" and tactile["shape"] == [224, 224, 3] and info["fps"] == 30
    assert tactile["info"]["video.fps"] == 30
    assert info["features"]["observation.state"]["shape"] == [6]
    assert info["total_episodes"] == 2 and info["total_frames"] > 550
    labels = read_episodes([workdir / "record_labels.jsonl"])
    assert [e.episode for e in labels] == [0, 1] and all(e.success for e in labels)  # the expert sorts right
    ds = LeRobotDataset("local/shake_sort", root=root)
    frame = ds[int(ds.meta.episodes["dataset_to_index"][0]) - 30]["observation.images.tactile"].numpy()
    grey = np.round(frame * 255)
    assert np.allclose(grey[0], grey[1], atol=3) and grey.max() > 60 and (grey[0].max(axis=0) > 0).all()


@pytest.mark.slow
@pytest.mark.timeout(660)
def test_the_main_jobs_class_figure_draws_from_the_recording(workdir: Path):
    # scripts/demo.sh's last step (examples/shake_sort_classes.py), on this recording: 2 episodes = 2 classes
    out = subprocess.run([sys.executable, str(SCRIPT.parent / "shake_sort_classes.py"),
                          "--root", str(workdir / "dataset"), "--labels", str(workdir / "record_labels.jsonl"),
                          "--out", str(workdir / "classes.png")],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-3000:]
    recorded = [line for line in out.stdout.splitlines() if ": episode " in line]
    assert len(recorded) == 2 and out.stdout.count("not recorded") == 2, out.stdout
    assert all("grey mean" in line and "max 0" not in line for line in recorded)  # a shake, not a blank frame
    from PIL import Image

    assert Image.open(workdir / "classes.png").size[0] > 1000


@pytest.mark.slow
@pytest.mark.timeout(660)
def test_train_rollout_and_eval_outputs(workdir: Path):
    from lerobot.policies.act.modeling_act import ACTPolicy

    policy = ACTPolicy.from_pretrained(workdir / "train" / "checkpoints" / "last" / "pretrained_model")
    assert "observation.images.tactile" in policy.config.input_features
    info = json.loads((workdir / "rollout_dataset" / "meta" / "info.json").read_text())
    assert info["total_episodes"] == 1 and "observation.images.tactile" in info["features"]
    rollout = read_episodes([workdir / "rollout"])
    assert [e.episode for e in rollout] == [0]  # no phantom box from the start-up or the return home
    result = json.loads((workdir / "eval" / "eval_info.json").read_text())
    assert result["overall"]["n_episodes"] == 1 and "pc_success" in result["overall"]
    labels = read_episodes([workdir / "eval"])
    assert len(labels) == 1 and labels[0].chosen is None and not labels[0].success  # 3 steps learn nothing
    assert (labels[0].episode, labels[0].seed) == (1000, 1000)  # held out: the dataset holds episodes 0, 1
    from spectrobot_lerobot.cli.report import build_report

    assert build_report([str(workdir / "eval")])["eval_info_checks"][0]["agrees"]


@pytest.mark.slow
@pytest.mark.timeout(660)
def test_sim_dataset_writes_what_lerobot_record_writes(workdir: Path, tmp_path: Path):
    recorded = json.loads((workdir / "dataset" / "meta" / "info.json").read_text())
    root = tmp_path / "sim"
    out = subprocess.run([str(Path(sys.executable).parent / "spectrobot-sim-dataset"), f"--root={root}",
                          "--episodes=1", "--episode_time_s=1", "--jobs=1", "--progress=false"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    generated = json.loads((root / "meta" / "info.json").read_text())
    for info in (recorded, generated):
        for feature in info["features"].values():
            feature.get("info", {}).clear()  # the codec settings differ on purpose (lossless here)
    assert generated["features"] == recorded["features"]
    assert (generated["fps"], generated["robot_type"]) == (recorded["fps"], recorded["robot_type"])
