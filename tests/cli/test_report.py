"""spectrobot-report on label files with known counts: scipy's Wilson intervals, confusion, figure."""

from __future__ import annotations

import json

import pytest
from PIL import Image
from scipy.stats import binomtest

from spectrobot_lerobot.cli.report import main
from spectrobot_lerobot.episodes import CONTENT_CLASSES, EPISODES_FILENAME, read_episodes, write_episode

from .conftest import run_in_process, run_main, run_script

# per condition: (true, chosen) -> count; 20 episodes per class as in the paper
PLAN = {
    "dragonfly": {("empty", "empty"): 19, ("empty", None): 1, ("1_spacer", "1_spacer"): 14,
                  ("1_spacer", "7_spacers"): 6, ("7_spacers", "7_spacers"): 15, ("7_spacers", "7_nuts"): 3,
                  ("7_spacers", None): 2, ("7_nuts", "7_nuts"): 12, ("7_nuts", "7_spacers"): 8},
    "blank": {("empty", None): 20, ("1_spacer", None): 20, ("7_spacers", "empty"): 1, ("7_spacers", None): 19,
              ("7_nuts", None): 20},
}


def write_plan(root):
    for condition, plan in PLAN.items():
        episode = 0
        successes = []
        for (true, chosen), n in plan.items():
            for i in range(n):  # of the undelivered boxes, every third never left the table
                lifted = chosen is not None or i % 3 != 0
                successes.append(write_episode(root / condition, episode, true, chosen, lifted=lifted,
                                               peak_g=2.0 if lifted and i % 2 == 0 else 0.4).success)
                episode += 1
        eval_info = {"per_task": [{"task_group": "shake_sort", "task_id": 0, "metrics": {"successes": successes}}]}
        (root / condition / "eval_info.json").write_text(json.dumps(eval_info))


def test_labels_round_trip_and_bad_lines_name_file_and_line(tmp_path):
    write_episode(tmp_path, 0, "7_nuts", None, condition="x")
    write_episode(tmp_path, 1, "empty", "empty")
    labels = read_episodes(tmp_path)
    assert [(e.true, e.chosen, e.success, e.condition) for e in labels] == [
        ("7_nuts", None, False, "x"), ("empty", "empty", True, tmp_path.name)]
    with (tmp_path / EPISODES_FILENAME).open("a") as f:
        f.write('{"episode": 2, "true": "nuts", "chosen": null, "success": false}\n')
    with pytest.raises(ValueError, match=rf"{EPISODES_FILENAME}:3: true='nuts' is invalid"):
        read_episodes(tmp_path)
    with pytest.raises(ValueError, match="success=true"):
        write_episode(tmp_path, 3, "empty", "7_nuts", success=True)


def test_report_matches_scipy_counts_grasp_failures_and_draws_the_bars(tmp_path):
    write_plan(tmp_path / "runs")
    result = run_script("spectrobot-report", f"--paths=[{tmp_path / 'runs'}]", f"--out={tmp_path / 'out'}")
    assert result.returncode == 0, result.stderr
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    conds = {c["condition"]: c for c in report["conditions"]}
    assert set(conds) == set(PLAN)
    for name, plan in PLAN.items():
        c = conds[name]
        n = sum(plan.values())
        k = sum(v for (t, ch), v in plan.items() if t == ch)
        ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
        assert (c["episodes"], c["successes"]) == (n, k)
        assert (c["ci_low"], c["ci_high"]) == (ci.low, ci.high)
        undelivered = [v for (_, ch), v in plan.items() if ch is None]
        assert c["grasp_failures"] == sum(len(range(0, v, 3)) for v in undelivered)  # never lifted
        assert c["not_delivered"] == sum(v - len(range(0, v, 3)) for v in undelivered)  # lifted, never released
        assert c["delivered"] == n - c["grasp_failures"] - c["not_delivered"]
        expected = [[plan.get((t, ch), 0) for ch in CONTENT_CLASSES] for t in CONTENT_CLASSES]
        assert c["confusion"]["counts"] == expected  # delivered episodes only
        shaken = sum(len(range(0, v, 2)) if ch is not None else len([i for i in range(0, v, 2) if i % 3])
                     for (_, ch), v in plan.items())
        assert (c["shaken"], c["shaken_of"]) == (shaken, n)
        assert f"{100 * k / n:5.1f} %" in result.stdout  # exact percentages: 75.0 %, not 75 %
    assert conds["dragonfly"]["per_class"]["7_nuts"]["successes"] == 12
    assert "7 metallic nuts     12/20   60.0 %" in result.stdout  # per-class rates, full class names
    assert all(check["agrees"] for check in report["eval_info_checks"]) and not report["warnings"]

    assert Image.open(tmp_path / "out" / "report.png").size[0] >= 700
    bars = {b["condition"]: b for b in report["plot"]["bars"]}
    assert bars["blank"]["rate"] == 0.0 and bars["dragonfly"]["rate"] == conds["dragonfly"]["success_rate"]
    assert bars["dragonfly"]["ci"] == [conds["dragonfly"]["ci_low"], conds["dragonfly"]["ci_high"]]


def test_a_disagreeing_eval_info_is_reported_episode_by_episode(tmp_path, capsys):
    write_plan(tmp_path)
    info = [{"episode_ix": i, "success": i == 5} for i in range(79)] + [{"episode_ix": 80, "success": False}]
    (tmp_path / "blank" / "eval_info.json").write_text(json.dumps({"per_episode": info}))
    assert run_main(main, [str(tmp_path / "blank" / EPISODES_FILENAME), "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "labels disagree" in out and "1/80 in eval_info.json" in out
    assert "success differs in episode(s) 5" in out
    assert "no label for eval episode(s) 80" in out and "labels for episode(s) 79 that eval_info.json" in out
    check = json.loads((tmp_path / "report.json").read_text())["eval_info_checks"][0]
    assert (check["disagreeing_episodes"], check["missing_labels"], check["extra_labels"]) == ([5], [80], [79])


def test_the_same_counts_in_other_episodes_do_not_agree(tmp_path, capsys):
    # equal totals are not enough: which episode succeeded must match
    write_episode(tmp_path, 0, "empty", "empty")
    write_episode(tmp_path, 1, "7_nuts", None)
    (tmp_path / "eval_info.json").write_text(json.dumps(
        {"per_task": [{"metrics": {"successes": [False, True]}}]}))
    assert run_main(main, [str(tmp_path), "--out", str(tmp_path)]) == 0
    assert "success differs in episode(s) 0, 1" in capsys.readouterr().out


def test_held_out_episodes_are_matched_to_eval_info_by_their_seeds(tmp_path, capsys):
    # lerobot-eval --seed=2000 with --env.seed_base=1000: the env numbers them 1000, 1001; eval_info 0, 1
    write_episode(tmp_path, 1001, "7_nuts", None, seed=2001)
    write_episode(tmp_path, 1000, "empty", "empty", seed=2000)
    (tmp_path / "eval_info.json").write_text(json.dumps({"per_task": [{"metrics": {"successes": [True, False]}}]}))
    assert run_main(main, [str(tmp_path), "--out", str(tmp_path)]) == 0
    assert "labels disagree" not in capsys.readouterr().out
    (tmp_path / "eval_info.json").write_text(json.dumps({"per_task": [{"metrics": {"successes": [False, True]}}]}))
    assert run_main(main, [str(tmp_path), "--out", str(tmp_path)]) == 0
    assert "success differs in episode(s) 0, 1" in capsys.readouterr().out


def test_the_old_positional_form_still_works(tmp_path):
    write_plan(tmp_path / "runs")
    result = run_in_process(main, str(tmp_path / "runs" / "blank"), "--out", str(tmp_path / "out"))
    assert result.returncode == 0, result.stderr
    assert [c["condition"] for c in json.loads((tmp_path / "out" / "report.json").read_text())["conditions"]] == [
        "blank"]


def test_labels_without_fates_count_undelivered_boxes_as_not_delivered(tmp_path, capsys):
    write_episode(tmp_path, 0, "empty", None)  # an older label: lifted and peak_g unknown
    assert run_main(main, [f"--paths=[{tmp_path}]", f"--out={tmp_path}"]) == 0
    c = json.loads((tmp_path / "report.json").read_text())["conditions"][0]
    assert (c["not_delivered"], c["grasp_failures"], c["shaken"]) == (1, 0, None)


@pytest.mark.parametrize("args, message", [
    ([], "paths is required"),
    (["--confidence=1.5"], "confidence=1.5 is invalid"),
    (["--confidence=true"], "confidence=True is invalid"),
])
def test_bad_arguments_are_one_line(tmp_path, capsys, args, message):
    write_episode(tmp_path, 0, "empty", "empty")
    paths = [] if message == "paths is required" else [f"--paths=[{tmp_path}]"]
    assert run_main(main, paths + args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err


def test_a_labels_file_that_is_not_utf8_is_named(tmp_path, capsys):
    (tmp_path / EPISODES_FILENAME).write_bytes(b'{"episode": 0, "true": "\xff"}\n')
    assert run_main(main, [f"--paths=[{tmp_path}]", f"--out={tmp_path}"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{tmp_path / EPISODES_FILENAME}: not a UTF-8 text file" in err[0], err


def test_no_labels_is_a_usage_error(tmp_path, capsys):
    assert run_main(main, [str(tmp_path)]) == 2
    assert f"no {EPISODES_FILENAME}" in capsys.readouterr().err
