"""spectrobot-saliency end to end: a tiny ACT trained for 3 steps by the stock lerobot-train on a generated
dataset, analysed twice (deterministically), with its attention; a stock diffusion policy (occlusion only);
bad settings refused with the setting named."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from spectrobot_lerobot.analysis.bands import frequency_bands
from spectrobot_lerobot.cli.saliency import main
from spectrobot_lerobot.dsp.spectrogram import SpectrogramSettings

from .conftest import BIN, run_main, run_script

CAMERA = "{width: 64, height: 32, n_fft: 256}"
SETTINGS = SpectrogramSettings(sample_rate=20_000.0, n_fft=256, width=64, height=32)
# 4 bands, 2 time patches, frames 0, 15, 30 of each 1.5 s episode, maps at 1 s
FAST = ["--band_hz=2500", "--patch_columns=32", "--map_time_s=1", "--progress=false", f"--camera={CAMERA}"]


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    work = tmp_path_factory.mktemp("saliency")
    result = run_script("spectrobot-sim-dataset", f"--root={work / 'dataset'}", "--episodes=2", "--episode_time_s=1.5",
                        f"--camera={CAMERA}", "--top_height=32", "--top_width=64", "--jobs=1", "--progress=false")
    assert result.returncode == 0, result.stderr[-3000:]
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "HF_HOME": str(work / "hf")}
    train = subprocess.run(
        [str(BIN / "lerobot-train"), "--dataset.repo_id=local/shake_sort", f"--dataset.root={work / 'dataset'}",
         "--policy.type=act", "--policy.device=cpu", "--policy.pretrained_backbone_weights=null",
         "--policy.push_to_hub=false", "--policy.dim_model=64", "--policy.dim_feedforward=128",
         "--policy.n_encoder_layers=1", "--policy.n_vae_encoder_layers=1", "--policy.chunk_size=10",
         "--policy.n_action_steps=10", "--steps=3", "--batch_size=2", "--num_workers=0", "--wandb.enable=false",
         f"--output_dir={work / 'train'}"], capture_output=True, text=True, timeout=300, env=env)
    assert train.returncode == 0, train.stderr[-3000:]
    return work


def checkpoint(work: Path) -> Path:
    return work / "train" / "checkpoints" / "last" / "pretrained_model"


def saliency(work: Path, out: str, *extra: str) -> dict:
    """The tool as a process of its own (the console script's main)."""
    args = [f"--policy.path={checkpoint(work)}", f"--dataset.root={work / 'dataset'}", f"--out={work / out}", *FAST,
            *extra]
    result = subprocess.run([sys.executable, "-m", "spectrobot_lerobot.cli.saliency", *args], capture_output=True,
                            text=True, timeout=300, env={**os.environ, "HF_HUB_OFFLINE": "1"})
    assert result.returncode == 0, result.stderr[-3000:]
    assert "act policy, 2 episodes, 4 bands of 2500 Hz" in result.stdout
    return json.loads((work / out / "saliency.json").read_text())


@pytest.fixture(scope="module")
def act_runs(work) -> tuple[dict, dict]:
    return saliency(work, "act1"), saliency(work, "act2")


def without_timing(result: dict) -> dict:
    return {k: v for k, v in result.items() if k not in ("timing",)} | {
        "policy": {**result["policy"], "path": None}, "out": None}


@pytest.mark.timeout(600)
def test_a_trained_act_runs_end_to_end_deterministically(work, act_runs):
    first, second = act_runs
    assert json.dumps(without_timing(first), sort_keys=True) == json.dumps(without_timing(second), sort_keys=True)
    bands = frequency_bands(SETTINGS, 2500.0)
    assert [b["rows"] for b in first["bands"]] == [[b.start, b.stop] for b in bands]
    assert first["policy"]["type"] == "act" and first["policy"]["chunk_shape"] == [10, 6]
    assert first["method"]["normalisation"].startswith("MEAN_STD") and first["method"]["noise_floor"] < 1e-9
    for e in first["episodes"]:
        assert e["frames"] == [0, 15, 30] and e["time_s"] == [0.0, 0.5, 1.0]
        sens = np.asarray(e["sensitivity"])
        assert sens.shape == (3, 4) and np.all(np.isfinite(sens)) and np.all(sens >= 0) and sens.max() > 0
        np.testing.assert_allclose(e["profile"], sens.mean(axis=0))
    assert len(first["maps"]) == 2  # one per class present (empty, 7 spacers), at 1 s
    for m in first["maps"]:
        assert m["frame"] == 30 and np.asarray(m["sensitivity"]).shape == (4, 2)
        assert np.asarray(m["attention"]).shape == (1, 2)  # ResNet layer4 of a 32 x 64 image
    for name in ("class_profiles.png", "episode_profiles.png", "map_episode000_frame0030.png"):
        assert (work / "act1" / name).stat().st_size > 10_000
    t = first["timing"]
    assert t["observations"] == 2 * 3 * (4 + 1) + 2 * (8 + 1) and t["ms_per_observation"] > 0


def test_attention_profiles_are_shares_of_softmax_weights(act_runs):
    result = act_runs[0]
    assert result["attention"]["available"] and result["attention"]["token_rows"] == [[0, 32]]
    for e in result["episodes"]:
        a = e["attention"]
        assert all(0 < s < 1 for s in a["share"])
        np.testing.assert_allclose(np.sum(a["tokens"], axis=1), a["share"], atol=1e-12)
        np.testing.assert_allclose(np.sum(a["rows"]), a["share_mean"], atol=1e-12)
        np.testing.assert_allclose(np.sum(a["bands"]), a["share_mean"], atol=1e-12)


def test_classes_average_successful_episodes_only(work, act_runs, capsys):
    labels = act_runs[0]["labels"]
    assert labels["report"][0]["episodes"] == 2 and labels["report"][0]["successes"] == 0  # 1.5 s: still grasping
    for entry in act_runs[0]["classes"].values():
        assert entry["sensitivity"]["n"] == 0 and entry["episodes"] == []
    assert sorted(sum((c["left_out_unsuccessful"] for c in act_runs[0]["classes"].values()), [])) == [0, 1]

    good = work / "good_labels.jsonl"
    lines = [json.loads(line) for line in (work / "dataset" / "spectrobot_episodes.jsonl").read_text().splitlines()]
    good.write_text("".join(json.dumps({**d, "chosen": d["true"], "success": True}) + "\n" for d in lines))
    out = work / "good"
    code = run_main(main, [f"--policy.path={checkpoint(work)}", f"--dataset.root={work / 'dataset'}",
                           f"--out={out}", f"--labels={good}", "--occluder=mean", "--maps_per_class=0", *FAST])
    assert code == 0, capsys.readouterr().err[-2000:]
    result = json.loads((out / "saliency.json").read_text())
    assert result["method"]["occluder"] == "mean: the per-pixel mean image of the 6 analysed frames"
    for e in result["episodes"]:
        entry = result["classes"][e["class"]]
        assert entry["episodes"] == [e["episode"]] and entry["sensitivity"]["n"] == 1
        np.testing.assert_allclose(entry["sensitivity"]["mean"], e["profile"])
        np.testing.assert_allclose(entry["attention"]["mean"], e["attention"]["profile"])
    assert result["maps"] == [] and (out / "class_timelines.png").is_file()
    assert "n=  1  sensitivity peak" in capsys.readouterr().out


def test_a_diffusion_policy_gets_the_occlusion_analysis_and_a_clear_word_on_attention(work, capsys):
    pytest.importorskip("diffusers", reason="LeRobot's diffusion policy needs lerobot[diffusion]")
    from lerobot.datasets import LeRobotDataset
    from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig
    from lerobot.policies.factory import make_policy, make_pre_post_processors

    ds = LeRobotDataset("local/shake_sort", root=work / "dataset")
    cfg = DiffusionConfig(device="cpu", crop_shape=None, down_dims=(16, 32), diffusion_step_embed_dim=16, n_groups=4,
                          num_inference_steps=2, horizon=8, n_action_steps=4, pretrained_backbone_weights=None,
                          spatial_softmax_num_keypoints=8, push_to_hub=False)
    policy = make_policy(cfg, ds_meta=ds.meta)
    pre, post = make_pre_post_processors(cfg, dataset_stats=ds.meta.stats)
    path = work / "diffusion"
    for part in (policy, pre, post):
        part.save_pretrained(path)
    code = run_main(main, [f"--policy.path={path}", f"--dataset.root={work / 'dataset'}", f"--out={work / 'diff'}",
                           "--maps_per_class=0", *FAST])
    captured = capsys.readouterr()
    assert code == 0, captured.err[-2000:]
    assert "attention: not available: policy type 'diffusion' has no attention" in captured.out
    result = json.loads((work / "diff" / "saliency.json").read_text())
    assert not result["attention"]["available"] and "diffusion" in result["attention"]["reason"]
    assert result["method"]["sampling"] == "one fixed noise draw for every input"
    assert result["method"]["noise_floor"] < 1e-9  # the same noise for every element: no sampling spread
    sens = np.asarray(result["episodes"][0]["sensitivity"])
    assert sens.shape == (3, 4) and np.all(np.isfinite(sens)) and sens.max() > 0


@pytest.mark.parametrize(("args", "message"), [
    (["--band_hz=10"], "band_hz=10.0 is invalid: it must be at least one image row"),
    (["--camera={width: 64, height: 64, n_fft: 256}"], "is 32 rows x 64 columns but --camera gives 64 x 64"),
    (["--episodes=[5]"], "episodes=[5] are invalid: the dataset has episodes 0..1"),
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
