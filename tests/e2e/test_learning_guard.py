"""A fast guard for the learning recipe of docs/results.md: examples/cpu_recipe.sh itself, shortened (4
demonstrations, a tiny ACT trained 150 steps whose loss must go down, 3 eval episodes with the tactile
image and 3 blanked), and the eval's per-episode labels, spectrobot-report and eval_info.json agreeing
episode by episode. All stock console scripts."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from spectrobot_lerobot.cli.report import build_report, eval_info_successes
from spectrobot_lerobot.episodes import read_episodes

RECIPE = Path(__file__).parents[2] / "examples" / "cpu_recipe.sh"
TINY = ("--policy.dim_model=64 --policy.dim_feedforward=128 --policy.n_encoder_layers=1 --policy.n_decoder_layers=1 "
        "--policy.n_vae_encoder_layers=1 --policy.chunk_size=10 --policy.n_action_steps=10 --policy.optimizer_lr=1e-3 "
        "--policy.optimizer_lr_backbone=1e-3 --log_freq=10")


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_the_recipe_learns_and_eval_labels_report_and_eval_info_agree(tmp_path: Path):
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}",
           "HF_HUB_OFFLINE": "1", "HF_HOME": str(tmp_path / "hf"), "EPISODES": "4", "EPISODE_S": "4",
           "STEPS": "150", "SAVE_FREQ": "150", "EVAL_EPISODES": "3", "EPISODE_LENGTH": "30", "WORKERS": "0",
           "TRAIN_ARGS": TINY}
    out = subprocess.run(["bash", str(RECIPE), str(tmp_path)], env=env, capture_output=True, text=True, timeout=840)
    assert out.returncode == 0, f"cpu_recipe.sh failed:\n{out.stdout[-3000:]}\n{out.stderr[-6000:]}"
    losses = [float(x) for x in re.findall(r"\bloss:([0-9.]+)", out.stdout + out.stderr)]
    assert len(losses) >= 10, losses
    assert sum(losses[-3:]) / 3 < 0.5 * sum(losses[:3]) / 3, losses  # it learns the demonstrations

    report = build_report([str(tmp_path / "eval")])
    assert sorted(c["condition"] for c in report["conditions"]) == ["blank", "tactile"]
    assert len(report["eval_info_checks"]) == 2 and all(c["agrees"] for c in report["eval_info_checks"])
    for condition in ("tactile", "blank"):
        folder = tmp_path / "eval" / condition
        labels = read_episodes([folder])
        # held-out episodes 1000.. (the dataset holds 0..3), eval_info numbers them 0.. in seed order
        assert [(e.episode, e.seed) for e in labels] == [(1000, 2000), (1001, 2001), (1002, 2002)]
        eval_info = json.loads((folder / "eval_info.json").read_text())
        assert eval_info_successes(eval_info) == {e.seed - 2000: e.success for e in labels}
        summary = next(c for c in report["conditions"] if c["condition"] == condition)
        assert summary["episodes"] == 3 and summary["successes"] == sum(e.success for e in labels)
    assert (tmp_path / "report" / "report.json").is_file() and (tmp_path / "report" / "report.png").is_file()
