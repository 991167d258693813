"""Record once, render many: a stock lerobot-record run with the raw sidecar, re-rendered to each of the
paper's four conditions; the alignment verified by reproducing the recorded frames; a mismatched sidecar
refused, naming the episode."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from spectrobot_lerobot.replay import SessionRenderer
from spectrobot_lerobot.sidecar import read_sessions

from .conftest import run_script

BIN = Path(sys.executable).parent
CONDITIONS = {  # the paper's four, all made from one 200 kS/s recording
    "200k_nfft4096": {},
    "200k_nfft512": {"n_fft": 512},
    "20k_nfft512": {"decimate": 10, "n_fft": 512},
    "20k_nfft64": {"decimate": 10, "n_fft": 64},
}


def record(root: Path, raw: Path, name: str, seed: int = 0) -> None:
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "HF_HOME": str(root / "hf")}
    cameras = (f"{{tactile: {{type: spectrobot, source: {{type: sim_world, sample_rate: 200000}}, n_fft: 4096, "
               f"raw_dir: {raw}}}}}")
    out = subprocess.run([str(BIN / "lerobot-record"), "--robot.type=spectrobot_sim_so101",
                          "--robot.sample_rate=200000", f"--robot.seed={seed}", f"--robot.cameras={cameras}",
                          "--teleop.type=spectrobot_sim_expert", f"--dataset.repo_id=local/{name}",
                          f"--dataset.root={root / name}", "--dataset.push_to_hub=false", "--dataset.single_task=t",
                          "--dataset.num_episodes=2", "--dataset.episode_time_s=2", "--dataset.reset_time_s=0.5",
                          "--dataset.fps=30", "--play_sounds=false", "--dataset.rgb_encoder.vcodec=h264",
                          "--dataset.rgb_encoder.crf=0", "--dataset.rgb_encoder.pix_fmt=yuvj444p"],
                         env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("rerender")
    record(root, root / "raw", "rec")
    return root


def rerender(recording: Path, out: str, camera: str = "{}", raw: str = "raw"):
    return run_script("spectrobot-rerender", f"--dataset.root={recording / 'rec'}", "--dataset.repo_id=local/rec",
                      f"--raw_dir={recording / raw}", f"--out_root={recording / out}", f"--camera={camera}",
                      "--progress=false")


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_the_original_settings_reproduce_the_recorded_frames_exactly(recording):
    from lerobot.datasets import LeRobotDataset

    result = rerender(recording, "same")
    assert result.returncode == 0, result.stderr[-3000:]
    assert "2 episodes verified" in result.stdout and "mean grey error 0.000" in result.stdout
    a = LeRobotDataset("local/rec", root=recording / "rec")
    b = LeRobotDataset("local/rec_rerendered", root=recording / "same")
    assert b.meta.total_frames == a.meta.total_frames and b.meta.total_episodes == 2
    for i in range(0, a.meta.total_frames, 7):
        x, y = a[i], b[i]
        for key in ("observation.images.tactile", "observation.images.top", "observation.state", "action"):
            np.testing.assert_array_equal(x[key].numpy(), y[key].numpy(), err_msg=f"{key} frame {i}")
        assert x["task"] == y["task"] and float(x["timestamp"]) == float(y["timestamp"])


@pytest.mark.slow
@pytest.mark.timeout(900)
@pytest.mark.parametrize("name", sorted(CONDITIONS))
def test_one_recording_gives_each_of_the_papers_conditions(recording, name):
    from lerobot.datasets import LeRobotDataset

    from spectrobot_lerobot.cli.rerender import Aligner, new_camera

    camera = "{" + ", ".join(f"{k}: {v}" for k, v in CONDITIONS[name].items()) + "}"
    result = rerender(recording, name, camera)
    assert result.returncode == 0, result.stderr[-3000:]
    out = LeRobotDataset("local/rec_rerendered", root=recording / name)
    sessions = read_sessions(recording / "raw")
    original = sessions[0].config()
    target = new_camera(original, CONDITIONS[name])
    settings = target.spectrogram_settings()
    assert settings.sample_rate == (20_000 if "decimate" in CONDITIONS[name] else 200_000)
    assert round(settings.seconds, 2) in (0.36, 2.88, 0.29, 2.30)
    # every frame is the new settings' render at the exact newest sample of the recorded frame
    aligner = Aligner(sessions, original, 0.0)
    src = LeRobotDataset("local/rec", root=recording / "rec")
    frames = [np.round(src[i]["observation.images.tactile"].numpy().transpose(1, 2, 0) * 255).astype(np.uint8)
              for i in range(int(src.meta.episodes["dataset_to_index"][0]))]
    match = aligner.match(0, frames)
    renderer = SessionRenderer(sessions[0], target)
    for k in (0, len(frames) // 2, len(frames) - 1):
        expected = renderer.image(aligner.deliveries[match.start + k].newest)
        got = np.round(out[k]["observation.images.tactile"].numpy().transpose(1, 2, 0) * 255).astype(np.uint8)
        np.testing.assert_array_equal(got, expected)


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_a_sidecar_of_another_recording_is_refused_naming_the_episode(recording):
    record(recording, recording / "other_raw", "other", seed=5)
    result = rerender(recording, "wrong", raw="other_raw")
    assert result.returncode == 2
    assert "episode 0: its" in result.stderr and "not reproduced by the raw sidecar" in result.stderr
    assert not (recording / "wrong").exists()  # nothing half-written is left
    shutil.rmtree(recording / "other", ignore_errors=True)
