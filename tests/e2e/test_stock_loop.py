"""The whole stock LeRobot loop on the simulated shake-sort world, through the real console scripts:
lerobot-record -> lerobot-train (ACT) -> lerobot-rollout -> lerobot-eval. No LeRobot code is changed."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from spectrobot_lerobot.episodes import read_episodes

BIN = Path(sys.executable).parent
TACTILE = "{tactile: {type: spectrobot, source: sim_world}}"


def run(tool: str, *args: str, cwd: Path) -> str:
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "HF_HOME": str(cwd / "hf")}
    out = subprocess.run([str(BIN / tool), *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=400)
    assert out.returncode == 0, f"{tool} failed:\n{out.stdout[-3000:]}\n{out.stderr[-6000:]}"
    return out.stdout + out.stderr


@pytest.fixture(scope="module")
def workdir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("stock_loop")


@pytest.fixture(scope="module")
def recorded(workdir: Path) -> Path:
    root = workdir / "shake_sort"
    run("lerobot-record", "--robot.type=spectrobot_sim_so101", f"--robot.cameras={TACTILE}",
        f"--robot.labels_path={workdir / 'record_labels.jsonl'}", "--teleop.type=spectrobot_sim_expert",
        "--dataset.repo_id=local/shake_sort", f"--dataset.root={root}", "--dataset.push_to_hub=false",
        "--dataset.single_task=sort the box by its content", "--dataset.num_episodes=2",
        "--dataset.episode_time_s=10", "--dataset.reset_time_s=1", "--dataset.fps=30", "--play_sounds=false",
        cwd=workdir)
    return root


@pytest.fixture(scope="module")
def checkpoint(workdir: Path, recorded: Path) -> Path:
    out = workdir / "train"
    run("lerobot-train", "--dataset.repo_id=local/shake_sort", f"--dataset.root={recorded}", "--policy.type=act",
        "--policy.device=cpu", "--policy.pretrained_backbone_weights=null", "--policy.push_to_hub=false",
        "--policy.chunk_size=10", "--policy.n_action_steps=10", "--steps=3", "--batch_size=2", "--save_freq=3",
        "--num_workers=0", "--wandb.enable=false", f"--output_dir={out}", cwd=workdir)
    return out / "checkpoints" / "last" / "pretrained_model"


@pytest.mark.slow
@pytest.mark.timeout(420)
def test_record_writes_tactile_video_and_labels(workdir: Path, recorded: Path):
    from lerobot.datasets import LeRobotDataset

    info = json.loads((recorded / "meta" / "info.json").read_text())
    tactile = info["features"]["observation.images.tactile"]
    assert tactile["dtype"] == "video" and tactile["shape"] == [224, 224, 3] and info["fps"] == 30
    assert tactile["info"]["video.fps"] == 30
    assert info["features"]["observation.state"]["shape"] == [6]
    assert info["total_episodes"] == 2 and info["total_frames"] > 500
    labels = read_episodes([workdir / "record_labels.jsonl"])
    assert [e.episode for e in labels] == [0, 1] and all(e.success for e in labels)  # the expert sorts right
    ds = LeRobotDataset("local/shake_sort", root=recorded)
    frame = ds[int(ds.meta.episodes["dataset_to_index"][0]) - 30]["observation.images.tactile"].numpy()
    grey = np.round(frame * 255)
    assert np.allclose(grey[0], grey[1], atol=3) and grey.max() > 60 and (grey[0].max(axis=0) > 0).all()


@pytest.mark.slow
@pytest.mark.timeout(420)
def test_train_rollout_and_eval_run_on_the_recorded_dataset(workdir: Path, checkpoint: Path):
    from lerobot.policies.act.modeling_act import ACTPolicy

    policy = ACTPolicy.from_pretrained(checkpoint)
    assert "observation.images.tactile" in policy.config.input_features

    rollout_root = workdir / "rollout"
    run("lerobot-rollout", "--strategy.type=episodic", "--robot.type=spectrobot_sim_so101",
        f"--robot.cameras={TACTILE}", f"--robot.labels_path={rollout_root}_labels.jsonl",
        f"--policy.path={checkpoint}", "--policy.device=cpu", "--dataset.repo_id=local/rollout_shake_sort",
        f"--dataset.root={rollout_root}", "--dataset.push_to_hub=false", "--dataset.single_task=sort the box",
        "--dataset.num_episodes=1", "--dataset.episode_time_s=2", "--dataset.reset_time_s=0", "--play_sounds=false",
        cwd=workdir)
    info = json.loads((rollout_root / "meta" / "info.json").read_text())
    assert info["total_episodes"] == 1 and "observation.images.tactile" in info["features"]

    eval_dir = workdir / "eval"
    run("lerobot-eval", "--env.type=spectrobot_shake_sort", "--env.episode_length=20",
        f"--env.labels_path={eval_dir / 'spectrobot_episodes.jsonl'}", f"--policy.path={checkpoint}",
        "--policy.device=cpu", "--eval.n_episodes=1", "--eval.batch_size=1", f"--output_dir={eval_dir}", cwd=workdir)
    result = json.loads((eval_dir / "eval_info.json").read_text())
    assert result["overall"]["n_episodes"] == 1 and "pc_success" in result["overall"]
    labels = read_episodes([eval_dir])
    assert len(labels) == 1 and labels[0].chosen is None and not labels[0].success  # 3 steps learn nothing
