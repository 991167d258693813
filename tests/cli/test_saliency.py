"""spectrobot-saliency end to end on the session's trained policy (tests/conftest.py `recipe`: the CPU
recipe shortened, a tiny ACT trained 10 steps by the stock lerobot-train on 4 generated demonstrations):
analysed twice (the same numbers: the tool promises it), with its attention; a stock diffusion policy
(occlusion only); bad settings refused with the setting named."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from system_parts import diffusers_env

from spectrobot_lerobot.analysis.bands import column_groups, frequency_bands
from spectrobot_lerobot.cli.saliency import main
from spectrobot_lerobot.dsp.spectrogram import SpectrogramSettings
from spectrobot_lerobot.episodes import EPISODES_FILENAME

from .conftest import BIN, run_in_process, run_main

CAMERA = "{height: 64, n_fft: 512}"  # the recipe's tactile camera: 64 x 224
SETTINGS = SpectrogramSettings(sample_rate=20_000.0, n_fft=512, height=64)
# 4 bands, 2 time patches, frames 0 and 60 of each 4 s episode, maps at 1 s: few observations, every part
FAST = ["--band_hz=2500", "--patch_columns=112", "--frame_stride=60", "--map_time_s=1", "--progress=false",
        f"--camera={CAMERA}"]
BANDS, PATCHES, FRAMES = len(frequency_bands(SETTINGS, 2500.0)), len(column_groups(224, 112)), [0, 60]


@pytest.fixture(scope="module")
def work(recipe, tmp_path_factory) -> Path:
    """A folder for this module's outputs, with the recipe's dataset and policy beside them."""
    work = tmp_path_factory.mktemp("saliency")
    (work / "dataset").symlink_to(recipe.dataset, target_is_directory=True)
    (work / "policy").symlink_to(recipe.policy, target_is_directory=True)
    return work


def checkpoint(work: Path) -> Path:
    return work / "policy"


def saliency_args(work: Path, out: str) -> list[str]:
    return [f"--policy.path={checkpoint(work)}", f"--dataset.root={work / 'dataset'}", f"--out={work / out}", *FAST]


@pytest.fixture(scope="module")
def act_runs(work, recipe_saliency) -> tuple[dict, dict]:
    """The tool twice: as a process of its own (the session's `recipe_saliency`, run in the lane: FAST's
    settings), then in this process with the same arguments."""
    args = recipe_saliency.argv[3:]
    assert [a for a in args if not a.startswith(("--policy.path=", "--dataset.root=", "--out="))] == FAST
    assert "act policy, 4 episodes, 4 bands of 2500 Hz" in recipe_saliency.output()
    (work / "act1").symlink_to(recipe_saliency.work / "act1", target_is_directory=True)
    same = [f"--out={work / 'act2'}" if a.startswith("--out=") else a for a in args]  # the same policy and dataset
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as the lane's process: the same reductions in the same order
    try:
        assert run_main(main, same) == 0
    finally:
        torch.set_num_threads(threads)
    return tuple(json.loads((work / out / "saliency.json").read_text()) for out in ("act1", "act2"))


def without_timing(result: dict) -> dict:
    return {k: v for k, v in result.items() if k not in ("timing",)} | {
        "policy": {**result["policy"], "path": None}, "out": None}


@pytest.mark.timeout(900)  # the first to ask for the session's `recipe` may wait for its run
def test_a_trained_act_runs_end_to_end_deterministically(work, act_runs):
    first, second = act_runs
    assert json.dumps(without_timing(first), sort_keys=True) == json.dumps(without_timing(second), sort_keys=True)
    bands = frequency_bands(SETTINGS, 2500.0)
    assert [b["rows"] for b in first["bands"]] == [[b.start, b.stop] for b in bands]
    assert first["policy"]["type"] == "act" and first["policy"]["chunk_shape"] == [10, 6]
    assert first["method"]["normalisation"].startswith("MEAN_STD")
    # the same numbers twice (promised: torch's deterministic mode); between batches of other sizes, rounding only
    assert first["method"]["determinism"].startswith("deterministic on CPU (torch.use_deterministic_algorithms)")
    # float32 rounding (an absolute floor) or a sliver of the sensitivities, never a spread of its own
    assert first["method"]["noise_floor"] <= 1e-5 + 1e-3 * max(max(e["profile"]) for e in first["episodes"])
    assert [e["episode"] for e in first["episodes"]] == [0, 1, 2, 3]
    for e in first["episodes"]:
        assert e["frames"] == FRAMES and e["time_s"] == [f / 30 for f in FRAMES]
        sens = np.asarray(e["sensitivity"])
        assert sens.shape == (len(FRAMES), BANDS) and np.all(np.isfinite(sens)) and np.all(sens >= 0)
        assert sens.max() > 0
        np.testing.assert_allclose(e["profile"], sens.mean(axis=0))
    classes = [json.loads(line)["true"] for line in (work / "dataset" / EPISODES_FILENAME).read_text().splitlines()]
    firsts = sorted(classes.index(c) for c in set(classes))  # no episode succeeds: each class's first is mapped
    assert [m["episode"] for m in first["maps"]] == firsts and len(firsts) >= 2
    for m in first["maps"]:
        assert m["frame"] == 30 and np.asarray(m["sensitivity"]).shape == (BANDS, PATCHES)
        assert np.asarray(m["attention"]).shape == (2, 7)  # ResNet layer4 of a 64 x 224 image
        assert (work / "act1" / f"map_episode{m['episode']:03d}_frame0030.png").stat().st_size > 10_000
    for name in ("class_profiles.png", "episode_profiles.png"):
        assert (work / "act1" / name).stat().st_size > 10_000
    t = first["timing"]
    assert t["observations"] == 4 * len(FRAMES) * (BANDS + 1) + len(firsts) * (BANDS * PATCHES + 1)
    assert t["ms_per_observation"] > 0


def test_attention_profiles_are_shares_of_softmax_weights(act_runs):
    result = act_runs[0]
    assert result["attention"]["available"] and result["attention"]["token_rows"] == [[0, 32], [32, 64]]
    for e in result["episodes"]:
        a = e["attention"]
        assert all(0 < s < 1 for s in a["share"])
        np.testing.assert_allclose(np.sum(a["tokens"], axis=1), a["share"], atol=1e-12)
        np.testing.assert_allclose(np.sum(a["rows"]), a["share_mean"], atol=1e-12)
        np.testing.assert_allclose(np.sum(a["bands"]), a["share_mean"], atol=1e-12)


def test_classes_average_successful_episodes_only(work, act_runs, capsys):
    labels = act_runs[0]["labels"]
    assert labels["report"][0]["episodes"] == 4 and labels["report"][0]["successes"] == 0  # 4 s: still shaking
    for entry in act_runs[0]["classes"].values():
        assert entry["sensitivity"]["n"] == 0 and entry["episodes"] == []
    assert sorted(sum((c["left_out_unsuccessful"] for c in act_runs[0]["classes"].values()), [])) == [0, 1, 2, 3]

    good = work / "good_labels.jsonl"
    lines = [json.loads(line) for line in (work / "dataset" / "spectrobot_episodes.jsonl").read_text().splitlines()]
    good.write_text("".join(json.dumps({**d, "chosen": d["true"], "success": True}) + "\n" for d in lines))
    out = work / "good"
    code = run_main(main, [f"--policy.path={checkpoint(work)}", f"--dataset.root={work / 'dataset'}",
                           f"--out={out}", f"--labels={good}", "--occluder=mean", "--maps_per_class=0",
                           "--episodes=[0,1]", *FAST])
    assert code == 0, capsys.readouterr().err[-2000:]
    result = json.loads((out / "saliency.json").read_text())
    assert result["method"]["occluder"] == f"mean: the per-pixel mean image of the {2 * len(FRAMES)} analysed frames"
    for e in result["episodes"]:
        entry = result["classes"][e["class"]]
        assert entry["episodes"] == [e["episode"]] and entry["sensitivity"]["n"] == 1
        np.testing.assert_allclose(entry["sensitivity"]["mean"], e["profile"])
        np.testing.assert_allclose(entry["attention"]["mean"], e["attention"]["profile"])
    assert result["maps"] == [] and (out / "class_timelines.png").is_file()
    assert "n=  1  sensitivity peak" in capsys.readouterr().out


def test_a_diffusion_policy_gets_the_occlusion_analysis_and_a_clear_word_on_attention(work):
    # a process of its own: diffusers is importable only there (scripts/diffusers.sh says why)
    env = diffusers_env()
    script = Path(__file__).with_name("diffusion_saliency.py")
    done = subprocess.run([sys.executable, str(script), str(work / "dataset"), str(work / "diffusion"),
                           f"--out={work / 'diff'}", "--maps_per_class=0", "--episodes=[0]", *FAST],
                          env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "attention: not available: policy type 'diffusion' has no attention" in done.stdout
    result = json.loads((work / "diff" / "saliency.json").read_text())
    assert not result["attention"]["available"] and "diffusion" in result["attention"]["reason"]
    assert result["method"]["sampling"] == "one fixed noise draw for every input"
    sens = np.asarray(result["episodes"][0]["sensitivity"])
    assert sens.shape == (len(FRAMES), BANDS) and np.all(np.isfinite(sens)) and sens.max() > 0
    # the same noise for every element: float rounding between batches, no sampling spread (that is ~1)
    assert result["method"]["noise_floor"] <= 1e-5 + 1e-3 * sens.max()


@pytest.mark.parametrize(("args", "message"), [
    (["--band_hz=10"], "band_hz=10.0 is invalid: it must be at least one image row"),
    (["--camera={height: 32, n_fft: 512}"], "is 64 rows x 224 columns but --camera gives 32 x 224"),
    (["--episodes=[5]"], "episodes=[5] are invalid: the dataset has episodes 0..3"),
    (["--occluder=grey"], "occluder='grey' is invalid: allowed ['blank', 'mean']"),
    (["--image_key=observation.images.wrist"], "image_key='observation.images.wrist' is not an image input"),
])
def test_bad_settings_are_refused_with_the_setting_named(work, capsys, args, message):
    fast = FAST[:-1] if any(a.startswith("--camera") for a in args) else FAST
    code = run_main(main, [f"--policy.path={checkpoint(work)}", f"--dataset.root={work / 'dataset'}",
                           f"--out={work / 'bad'}", *fast, *args])
    assert code == 2 and message in capsys.readouterr().err


def test_required_settings_are_named(capsys):
    assert run_main(main, ["--out=x"]) == 2
    err = capsys.readouterr().err
    assert "policy.path is required" in err and "dataset.root is required" in err


def policy_folder(tmp: Path, config: str | None, weights: bool = True) -> Path:
    path = tmp / "policy"
    path.mkdir()
    if config is not None:
        (path / "config.json").write_text(config)
    if weights:
        (path / "model.safetensors").write_bytes(b"\0" * 16)
    return path


POLICY_ATTACKS = [  # (attack, config.json, weights present, words of the one error line)
    ("config.json that is not JSON", "{type: act,,", True, ["config.json is not JSON"]),
    ("config.json naming no type", "[1, 2]", True, ["config.json names no policy type"]),
    ("a bare non-ACT config.json", '{"type": "diffusion"}', False, ["holds no trained weights (model.safetensors)"]),
    ("no config.json", None, True, ["is not a pretrained_model folder (no config.json)"]),
]


def bad_policy_args(tmp: Path, config: str | None, weights: bool) -> list[str]:
    dataset = tmp / "dataset"
    (dataset / "meta").mkdir(parents=True)
    (dataset / "meta" / "info.json").write_text("{}")  # refused before the dataset is read
    path = policy_folder(tmp, config, weights)
    return [f"--policy.path={path}", f"--dataset.root={dataset}", f"--out={tmp / 'never'}", *FAST]


# one row through the installed script (the one line is all its process prints), in the session's lane
LANE_JOBS = {"saliency_script_bad_policy": lambda work: {
    "argv": [str(BIN / "spectrobot-saliency"), *bad_policy_args(work, *POLICY_ATTACKS[0][1:3])], "timeout": 120}}


@pytest.mark.parametrize(("attack", "config", "weights", "words"), POLICY_ATTACKS, ids=[a[0] for a in POLICY_ATTACKS])
def test_a_policy_folder_that_is_no_trained_policy_is_one_error_line(tmp_path, lane, attack, config, weights, words):
    if attack == POLICY_ATTACKS[0][0]:
        job = lane["saliency_script_bad_policy"]
        tmp_path, result = job.work, job.result()
    else:  # the others in this process
        result = run_in_process(main, *bad_policy_args(tmp_path, config, weights))
    assert result.returncode == 2, result.stderr[-3000:]
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("spectrobot-saliency: error: "), result.stderr[-3000:]
    for w in words:
        assert w in lines[0], lines[0]
    assert not (tmp_path / "never").exists()  # nothing downloaded, built or written


def test_no_episodes_is_refused_before_anything_is_written(tmp_path):
    result = run_in_process(main, f"--policy.path={tmp_path}", f"--dataset.root={tmp_path}",
                            f"--out={tmp_path / 'empty'}", *FAST, "--episodes=[]")
    assert result.returncode == 2, result.stderr[-3000:]
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "episodes=[] is invalid" in lines[0], result.stderr
    assert not (tmp_path / "empty").exists()


@pytest.mark.timeout(900)  # the first to ask may wait for the session's training
def test_a_policy_trained_on_other_images_is_refused_naming_both_shapes(work):
    # the recipe's policy saw 64 x 224 tactile images; this dataset's are 224 x 224 (its top camera is the same)
    from spectrobot_lerobot.cli import sim_dataset

    made = run_in_process(sim_dataset.main, f"--root={work / 'big'}", "--episodes=1", "--episode_time_s=1",
                          "--camera={n_fft: 512}", "--top_height=48", "--top_width=64", "--box_spread=0", "--jobs=1",
                          "--progress=false")
    assert made.returncode == 0, made.stderr[-3000:]
    result = run_in_process(main, f"--policy.path={checkpoint(work)}", f"--dataset.root={work / 'big'}",
                            f"--out={work / 'big_out'}", *FAST[:-1], "--camera={n_fft: 512}")
    assert result.returncode == 2, result.stderr[-3000:]
    line = result.stderr.strip().splitlines()[-1]
    assert "trained on observation.images.tactile images of 3 x 64 x 224" in line and "holds 3 x 224 x 224" in line
    assert not (work / "big_out").exists()


@pytest.mark.timeout(900)  # the first to ask may wait for the session's training
def test_labels_that_are_not_utf8_are_refused_naming_the_file(work, capsys):
    labels = work / "latin1.jsonl"
    labels.write_bytes('{"episode": 0, "true": "caf\xe9"}\n'.encode("latin-1"))
    code = run_main(main, [f"--policy.path={checkpoint(work)}", f"--dataset.root={work / 'dataset'}",
                           f"--out={work / 'latin'}", *FAST, f"--labels={labels}"])
    err = capsys.readouterr().err
    assert code == 2 and f"labels: {labels}: not a UTF-8 text file" in err, err
