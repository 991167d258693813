"""A fast guard for the learning recipe of docs/results.md: examples/cpu_recipe.sh itself, shortened (4
demonstrations, a tiny ACT trained 10 steps of batch 4 whose loss must go down, 3 eval episodes with the tactile
image and 3 blanked), and the eval's per-episode labels, spectrobot-report and eval_info.json agreeing
episode by episode. All stock console scripts, on the venv's LeRobot 0.6.1 and again on LeRobot 0.7.x
(scripts/lerobot07.sh's overlay; there the tactile condition only: conftest.RECIPE_CONDITIONS). The runs are
the session's `recipe` and `recipe_lerobot07` (tests/conftest.py): the saliency tests analyse the first one's
dataset and policy, so the suite trains it once per version."""

from __future__ import annotations

import json
import re

import pytest
from conftest import RECIPE_CONDITIONS

from spectrobot_lerobot.cli.report import build_report, eval_info_successes
from spectrobot_lerobot.episodes import read_episodes


@pytest.fixture(scope="module", params=["recipe", "recipe_lerobot07"], ids=["lerobot06", "lerobot07"])
def recipe_run(request: pytest.FixtureRequest):
    """A finished recipe run, and the LeRobot version its stage line says ran it."""
    recipe = request.getfixturevalue(request.param)
    version = re.search(r"spectrobot: \S+ LeRobot (\S+);", recipe.log)
    assert version, recipe.log[:2000]
    lerobot07 = request.param.endswith("lerobot07")
    assert version[1].startswith("0.7." if lerobot07 else "0.6."), version[1]
    return recipe, sorted(RECIPE_CONDITIONS["lerobot07" if lerobot07 else "lerobot06"].split())


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_the_recipe_learns_and_eval_labels_report_and_eval_info_agree(recipe_run):
    recipe, conditions = recipe_run
    tmp_path = recipe.work
    losses = [float(x) for x in re.findall(r"\bloss:([0-9.]+)", recipe.log)]
    assert len(losses) >= 10, losses
    assert sum(losses[-3:]) / 3 < 0.5 * sum(losses[:3]) / 3, losses  # it learns the demonstrations

    # the policy sees what the recipe's CAMERAS name (tactile, top), at the recorded shapes, and the joints
    features = json.loads((recipe.policy / "config.json").read_text())["input_features"]
    assert features == {"observation.state": {"type": "STATE", "shape": [6]},
                        "observation.images.tactile": {"type": "VISUAL", "shape": [3, 64, 224]},
                        "observation.images.top": {"type": "VISUAL", "shape": [3, 48, 64]}}

    report = build_report([str(tmp_path / "eval")])
    assert sorted(c["condition"] for c in report["conditions"]) == conditions
    assert len(report["eval_info_checks"]) == len(conditions) and all(c["agrees"] for c in report["eval_info_checks"])
    for condition in conditions:
        folder = tmp_path / "eval" / condition
        labels = read_episodes([folder])
        # held out by default: lerobot-eval's default seed 1000 plays env episodes 1000.. (the dataset holds
        # 0..3), eval_info numbers them 0.. in seed order
        assert [(e.episode, e.seed) for e in labels] == [(1000, 1000), (1001, 1001), (1002, 1002)]
        assert all(e.lifted is not None and e.peak_g is not None for e in labels)  # the fates are recorded
        eval_info = json.loads((folder / "eval_info.json").read_text())
        assert eval_info_successes(eval_info) == {e.seed - 1000: e.success for e in labels}
        summary = next(c for c in report["conditions"] if c["condition"] == condition)
        assert summary["episodes"] == 3 and summary["successes"] == sum(e.success for e in labels)
    assert (tmp_path / "report" / "report.json").is_file() and (tmp_path / "report" / "report.png").is_file()
