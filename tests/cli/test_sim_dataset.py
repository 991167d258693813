"""spectrobot-sim-dataset: the gym env's episodes as a LeRobot dataset, frame for frame, written in parallel
shares and merged by LeRobot; tactile video lossless. The installed script runs on LeRobot 0.7 (scripts/
lerobot07.sh's overlay: its writer and merge), and the venv's 0.6.1 reads what it wrote; the recipe's run of it
(tests/conftest.py `recipe`) is on 0.6.1."""

from __future__ import annotations

import numpy as np
import pytest

from spectrobot_lerobot.cli.sim_dataset import main
from spectrobot_lerobot.episodes import read_episodes
from spectrobot_lerobot.sim.env import ShakeSortEnv
from spectrobot_lerobot.sim.expert import expert_action

from .conftest import BIN, run_in_process

CAMERA = {"n_fft": 256, "width": 64, "height": 32}
FIRST, EPISODES, SECONDS = 2, 3, 1.5


def _dataset_run(work):
    """The installed script, as a process of its own in the session's lane (tests/conftest.py)."""
    return {"argv": [str(BIN / "spectrobot-sim-dataset"), f"--root={work / 'dataset'}", f"--episodes={EPISODES}",
                     f"--first_episode={FIRST}", f"--episode_time_s={SECONDS}",
                     "--camera={n_fft: 256, width: 64, height: 32}", "--jobs=2", "--progress=false"]}


LANE_JOBS = {"sim_dataset_2_jobs": lambda work: {**_dataset_run(work), "lerobot07": True}}


@pytest.fixture(scope="module")
def dataset(lane):
    from system_parts import require_lerobot07

    require_lerobot07()
    job = lane["sim_dataset_2_jobs"]
    result = job.result()
    assert result.returncode == 0, result.stderr[-3000:]
    assert "x real time, 2 jobs" in result.stdout
    # --progress=false: no bar, not even the datasets library's "Map:" per saved episode
    assert "Map:" not in result.stderr and "it/s" not in result.stderr
    return job.work / "dataset"


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_frames_states_and_actions_are_the_envs(dataset):
    from lerobot.datasets import LeRobotDataset

    ds = LeRobotDataset("local/shake_sort", root=dataset)
    assert ds.meta.total_episodes == EPISODES and ds.fps == 30 and ds.meta.robot_type == "spectrobot_sim_so101"
    steps = round(SECONDS * 30)
    env = ShakeSortEnv(tactile=CAMERA)
    for i in range(EPISODES):
        start = int(ds.meta.episodes["dataset_from_index"][i])
        assert int(ds.meta.episodes["dataset_to_index"][i]) - start == steps
        obs, _ = env.reset(seed=FIRST + i)
        for k in range(steps):
            item = ds[start + k]
            tactile = np.round(item["observation.images.tactile"].numpy() * 255).astype(np.uint8).transpose(1, 2, 0)
            np.testing.assert_array_equal(tactile, obs["pixels"]["tactile"], err_msg=f"episode {i} frame {k}")
            top = np.round(item["observation.images.top"].numpy() * 255).astype(int).transpose(1, 2, 0)
            assert np.abs(top - obs["pixels"]["top"]).max() <= 1  # colour through full-range 4:4:4: +-1
            np.testing.assert_array_equal(item["observation.state"].numpy(), obs["agent_pos"])
            action = expert_action(env.episode, env.world.time, 0)
            np.testing.assert_array_equal(item["action"].numpy(), action.astype(np.float32))
            obs, *_ = env.step(action)
    env.close()


@pytest.mark.slow
def test_one_label_per_episode_numbered_like_the_dataset(dataset):
    labels = read_episodes([dataset])
    env = ShakeSortEnv()
    contents = []
    for i in range(EPISODES):
        env.reset(seed=FIRST + i)
        contents.append(env.episode.content)
    assert [e.episode for e in labels] == list(range(EPISODES))
    assert [e.true for e in labels] == contents
    assert all(e.chosen is None and e.steps == round(SECONDS * 30) for e in labels)  # 1.5 s: still grasping


def test_bad_settings_are_refused_with_the_field_named(tmp_path):
    # the tool's main() in this process: its installed script runs in the `dataset` fixture
    result = run_in_process(main, f"--root={tmp_path / 'x'}", "--camera={n_fft: 100}")
    assert result.returncode == 2 and "n_fft=100 is invalid" in result.stderr
    result = run_in_process(main, f"--root={tmp_path}")
    assert result.returncode == 2 and "exists already" in result.stderr
    result = run_in_process(main, f"--root={tmp_path / 'y'}", "--box_spread=2")
    assert result.returncode == 2 and "box_spread=2" in result.stderr
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()


def test_the_camera_settings_come_from_a_config_file_too(tmp_path):
    from spectrobot_lerobot.cli.common import parse_config
    from spectrobot_lerobot.cli.sim_dataset import SimDatasetConfig

    path = tmp_path / "short_window.yaml"
    path.write_text(f"root: {tmp_path / 'd'}\nepisodes: 4\ncamera: {{n_fft: 64, height: 112}}\n")
    cfg = parse_config(SimDatasetConfig, [f"--config_path={path}", "--episodes=8"])  # the command line wins
    camera = cfg.camera_config()
    assert (camera.n_fft, camera.height, cfg.episodes) == (64, 112, 8)
    path.write_text(f"root: {tmp_path / 'e'}\ncamera: {{n_fft: 100}}\n")
    result = run_in_process(main, f"--config_path={path}")
    assert result.returncode == 2 and "n_fft=100 is invalid" in result.stderr
