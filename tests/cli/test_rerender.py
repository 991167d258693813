"""Record once, render many: a stock lerobot-record run with the raw sidecar, re-rendered to each of the
paper's four conditions; the alignment verified by reproducing the recorded frames; a mismatched sidecar
refused, naming the episode. The recordings are made by lerobot-record's entry point in the session's lane
(tests/conftest.py); spectrobot-rerender runs in this process (its main()), and as the installed script in
one test (what that process prints on stderr)."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from spectrobot_lerobot.replay import SessionRenderer
from spectrobot_lerobot.sidecar import read_sessions

from .conftest import BIN, run_in_process, run_script

CONDITIONS = {  # the paper's four, all made from one 200 kS/s recording
    "200k_nfft4096": {},
    "200k_nfft512": {"n_fft": 512},
    "20k_nfft512": {"decimate": 10, "n_fft": 512},
    "20k_nfft64": {"decimate": 10, "n_fft": 64},
}


def record(root: Path, raw: Path, name: str, seed: int = 0, rate: int = 200_000, camera: str = "n_fft: 4096"
           ) -> list[str]:
    """The arguments of a stock lerobot-record run of 2 episodes with the raw sidecar."""
    cameras = (f"{{tactile: {{type: spectrobot, source: {{type: sim_world, sample_rate: {rate}}}, {camera}, "
               f"raw_dir: {raw}}}}}")
    return ["--robot.type=spectrobot_sim_so101", f"--robot.sample_rate={rate}",
            f"--robot.seed={seed}", f"--robot.cameras={cameras}", "--teleop.type=spectrobot_sim_expert",
            f"--dataset.repo_id=local/{name}", f"--dataset.root={root / name}", "--dataset.push_to_hub=false",
            "--dataset.single_task=t", "--dataset.num_episodes=2", "--dataset.episode_time_s=2",
            "--dataset.reset_time_s=0.5", "--dataset.fps=30", "--play_sounds=false",
            "--dataset.rgb_encoder.vcodec=h264", "--dataset.rgb_encoder.crf=0",
            "--dataset.rgb_encoder.pix_fmt=yuvj444p"]


# lerobot-record's entry point (what the console script calls), once per recording, in one process: a process
# of its own per recording would import torch and LeRobot again (~9 CPU-s each) for no other difference
RECORD_EACH = """import json, sys
from lerobot.scripts.lerobot_record import main
for args in json.loads(sys.argv[1]):
    sys.argv = ["lerobot-record", *args]
    main()
"""


def _recordings(work: Path) -> dict:
    """The three recordings this module re-renders, by lerobot-record's entry point, one after the other in one
    process in the session's lane (tests/conftest.py): `rec`, another of seed 5, and an all-black one at 20 kS/s
    (a dB window far above the signal)."""
    runs = [record(work, work / "raw", "rec"), record(work, work / "other_raw", "other", seed=5),
            record(work, work / "black_raw", "black", rate=20_000, camera="n_fft: 512, db_min: 200, db_max: 210")]
    return {"argv": [str(BIN / "python"), "-c", RECORD_EACH, json.dumps(runs)], "timeout": 600}


LANE_JOBS = {"rerender_recordings": _recordings}


@pytest.fixture(scope="module")
def recording(lane) -> Path:
    job = lane["rerender_recordings"]
    result = job.result()
    assert result.returncode == 0, result.stderr[-3000:]
    return job.work


def rerender(recording: Path, out: str, camera: str = "{}", raw: str | Path = "raw", dataset: str = "rec",
             *extra: str, installed: bool = False):
    """spectrobot-rerender on the recording: its main() in this process, or (`installed`) the console script."""
    args = (f"--dataset.root={recording / dataset}", f"--dataset.repo_id=local/{dataset}",
            f"--raw_dir={recording / raw}", f"--out_root={recording / out}", f"--camera={camera}", "--progress=false",
            *extra)
    if installed:
        return run_script("spectrobot-rerender", *args)
    from spectrobot_lerobot.cli.rerender import main

    return run_in_process(main, *args)


@pytest.fixture(scope="module")
def recorded_frames(recording: Path) -> list[np.ndarray]:
    """The recorded tactile frames of `rec`'s episode 0, as 8-bit images."""
    from lerobot.datasets import LeRobotDataset

    src = LeRobotDataset("local/rec", root=recording / "rec")
    return [np.round(src[i]["observation.images.tactile"].numpy().transpose(1, 2, 0) * 255).astype(np.uint8)
            for i in range(int(src.meta.episodes["dataset_to_index"][0]))]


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
def test_one_recording_gives_each_of_the_papers_conditions(recording, recorded_frames, name):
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
    match = aligner.match(0, recorded_frames)
    renderer = SessionRenderer(sessions[0], target)
    for k in (0, len(recorded_frames) // 2, len(recorded_frames) - 1):
        expected = renderer.image(aligner.deliveries[match.start + k].newest)
        got = np.round(out[k]["observation.images.tactile"].numpy().transpose(1, 2, 0) * 255).astype(np.uint8)
        np.testing.assert_array_equal(got, expected)


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_a_sidecar_of_another_recording_is_refused_naming_the_episode(recording):
    result = rerender(recording, "wrong", raw="other_raw")
    assert result.returncode == 2
    assert "episode 0: its" in result.stderr and "not reproduced by the raw sidecar" in result.stderr
    assert not (recording / "wrong").exists()  # nothing half-written is left
    shutil.rmtree(recording / "other", ignore_errors=True)


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_a_featureless_recording_is_refused_naming_the_ambiguous_episode(recording):
    # all black: a dB window far above the signal, the case re-rendering exists for (2 s episodes, 0.5 s reset:
    # each episode fits at about 16 places, and the episode order pins none)
    result = rerender(recording, "black_out", "{db_min: -120, db_max: -40}", raw="black_raw", dataset="black")
    assert result.returncode == 2, result.stderr[-3000:]
    line = result.stderr.strip().splitlines()[-1]
    found = re.match(r"spectrobot-rerender: error: episode 0: its (\d+) tactile frames match (\d+) placements", line)
    assert found and int(found[1]) > 50 and int(found[2]) > 1, line
    assert "featureless or periodic" in line and "Traceback" not in result.stderr
    assert not (recording / "black_out").exists()


def damage_chunk(raw: Path) -> None:
    """Samples 0-499 of the first chunk changed, the file still a valid .npy of the same length."""
    chunk = sorted(raw.glob("*/ch0/chunk-000000.npy"))[0]
    x = np.load(chunk)
    x[:500] = 0.0
    np.save(chunk, x)


def cut_frames_csv_mid_file(raw: Path) -> None:
    path = next(raw.glob("*/frames.csv"))
    lines = path.read_text().splitlines(keepends=True)
    lines[5] = lines[5][:4] + "\n"
    path.write_text("".join(lines))


SIDECAR_ATTACKS = [  # (attack, how, exit status, words of the one error line)
    ("damaged samples 0-499, re-rendered with n_fft 8192", damage_chunk, "{n_fft: 8192}", 1,
     ["ch0/chunk-000000.npy", "changed after recording", "CRC-32"]),
    ("frames.csv missing", lambda raw: next(raw.glob("*/frames.csv")).unlink(), "{}", 1, ["frames.csv: missing"]),
    ("deliveries.csv missing", lambda raw: next(raw.glob("*/deliveries.csv")).unlink(), "{}", 1,
     ["deliveries.csv: missing"]),
    ("chunks.csv missing", lambda raw: next(raw.glob("*/ch0/chunks.csv")).unlink(), "{}", 1,
     ["chunks.csv: missing"]),
    ("ch0/ missing", lambda raw: shutil.rmtree(next(raw.glob("*/ch0"))), "{}", 1, ["ch0: missing"]),
    ("meta.json not JSON", lambda raw: next(raw.glob("*/meta.json")).write_text("{not json"), "{}", 1,
     ["meta.json: not readable JSON"]),
    ("a truncated chunk", lambda raw: (lambda p: p.write_bytes(p.read_bytes()[:1000]))(
        sorted(raw.glob("*/ch0/chunk-*.npy"))[3]), "{}", 1, ["chunk-000003.npy", "truncated"]),
    ("frames.csv cut inside the file", cut_frames_csv_mid_file, "{}", 1, ["frames.csv: line 6"]),
]


@pytest.mark.slow
@pytest.mark.timeout(900)
@pytest.mark.parametrize(("attack", "how", "camera", "code", "words"), SIDECAR_ATTACKS,
                         ids=[a[0] for a in SIDECAR_ATTACKS])
def test_a_damaged_sidecar_is_refused_in_one_line_naming_the_file(recording, tmp_path, attack, how, camera, code,
                                                                    words):
    raw = tmp_path / "raw"
    shutil.copytree(recording / "raw", raw)
    how(raw)
    # one row through the installed script: the one line is all that process prints on stderr
    result = rerender(recording, f"out_{tmp_path.name}", camera, raw=raw, installed=attack == "meta.json not JSON")
    assert result.returncode == code, result.stderr[-3000:]
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("spectrobot-rerender: error: "), result.stderr[-3000:]
    for w in words:
        assert w in lines[0], lines[0]
    assert not (recording / f"out_{tmp_path.name}").exists()


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_a_killed_recordings_cut_last_frame_row_is_dropped_not_refused(recording, tmp_path):
    raw = tmp_path / "raw"
    shutil.copytree(recording / "raw", raw)
    path = next(raw.glob("*/frames.csv"))
    path.write_text(path.read_text()[:-7])  # the last row cut mid-way, as a kill leaves it
    result = rerender(recording, f"cut_{tmp_path.name}", raw=raw)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "2 episodes verified" in result.stdout


@pytest.mark.parametrize("shape", [(224, 224, 3), (64, 224, 3), (37, 50, 3)])
def test_the_thumbnails_bound_the_mean_grey_error_from_below(shape):
    # what lets a lossy dataset's placements be searched on thumbnails without missing the true one
    from spectrobot_lerobot.cli.rerender import thumbnail

    rng = np.random.default_rng(1)
    for _ in range(50):
        a = rng.integers(0, 256, shape).astype(np.uint8)
        b = np.clip(a.astype(int) + rng.integers(-6, 7, shape) * (rng.random(shape) < 0.3), 0, 255).astype(np.uint8)
        for x, y in ((a, b), (a, rng.integers(0, 256, shape).astype(np.uint8))):
            bound = np.abs(thumbnail(x) - thumbnail(y)).sum()
            assert bound <= np.abs(x.astype(int) - y.astype(int)).mean() + 1e-9
    assert np.abs(thumbnail(a) - thumbnail(np.zeros_like(a))).sum() == pytest.approx(a.mean())  # tight on a shift


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_a_tolerance_places_the_episodes_through_the_thumbnails_as_exactly(recording):
    # the lossy path (a codec's error allowed): candidates found on thumbnails, then checked on full frames
    result = rerender(recording, "tolerant", "{}", "raw", "rec", "--tolerance=3")
    assert result.returncode == 0, result.stderr[-3000:]
    assert "2 episodes verified" in result.stdout and "mean grey error 0.000, tolerance 3" in result.stdout
