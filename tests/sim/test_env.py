"""The gym env for lerobot-eval: gymnasium's own checker, LeRobot's features, the expert succeeds."""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from lerobot.envs.utils import env_to_policy_features, preprocess_observation

from spectrobot_lerobot.episodes import read_episodes
from spectrobot_lerobot.sim.env import ShakeSortEnv, ShakeSortEnvConfig
from spectrobot_lerobot.sim.expert import expert_action


def test_gymnasium_env_checker_passes():
    env = ShakeSortEnv()
    check_env(env, skip_render_check=False)
    env.close()


def test_observations_match_the_recorded_dataset_features():
    cfg = ShakeSortEnvConfig()
    features = env_to_policy_features(cfg)
    assert features["observation.images.tactile"].shape == (3, 224, 224)
    assert features["observation.images.top"].shape == (3, 96, 128)
    assert features["observation.state"].shape == (6,)
    env = gym.make(cfg.gym_id, **cfg.gym_kwargs)
    obs, _ = env.reset(seed=0)
    batch = preprocess_observation({k: (np.stack([v]) if k == "agent_pos" else {n: np.stack([i]) for n, i in v.items()})
                                    for k, v in obs.items()})
    assert set(batch) == {"observation.images.top", "observation.images.tactile", "observation.state"}
    env.close()


def test_expert_succeeds_and_episodes_are_labelled(tmp_path):
    labels = tmp_path / "spectrobot_episodes.jsonl"
    env = ShakeSortEnv(labels_path=str(labels), episode_length=400)
    for seed in range(4):
        env.reset(seed=seed)
        info = {}
        for _ in range(400):
            _, reward, terminated, _, info = env.step(expert_action(env.episode, env.world.time, 0))
            if terminated:
                break
        assert info["is_success"] and reward == 1.0
    env.close()
    got = read_episodes([labels])
    assert [e.episode for e in got] == [0, 1, 2, 3] and all(e.success for e in got)
    assert sorted(e.true for e in got) == sorted(["empty", "1_spacer", "7_spacers", "7_nuts"])


def test_first_tactile_frame_has_a_full_history_like_the_recording():
    env = ShakeSortEnv()
    obs, _ = env.reset(seed=0)
    assert (obs["pixels"]["tactile"][:, :, 0].max(axis=0) > 0).all()
    env.close()


def test_bad_tactile_settings_fail_at_configuration():
    with pytest.raises(ValueError, match="n_fft"):
        ShakeSortEnvConfig(tactile={"n_fft": 100})


SETTINGS = [
    {},
    {"n_fft": 64, "f_max": 6_000.0, "db_min": -105.0, "db_max": -60.0, "width": 96, "height": 48},
    {"blank": True, "blank_level": 77},
    {"window": "hann", "sensor": "iepe_accelerometer", "n_fft": 256},
]


@pytest.mark.parametrize("tactile", SETTINGS, ids=["default", "short-band-window", "blank", "hann-preset"])
def test_env_frames_equal_the_recording_cameras_frames(tactile):
    """The env's tactile image and a live spectrobot camera on the same world samples, step by step."""
    from spectrobot_lerobot import SpectrobotCamera
    from spectrobot_lerobot.config import camera_config
    from spectrobot_lerobot.sim.world import drop_world, get_world

    env = ShakeSortEnv(tactile=tactile)
    obs, _ = env.reset(seed=3)
    world = get_world("env-vs-camera", seed=0, stream=3 + 1)  # the env's world for episode 3
    world.sync = lambda: None  # this test drives the world, in simulated time like the env
    camera = SpectrobotCamera(camera_config({**tactile, "source": {"type": "sim_world", "world": "env-vs-camera"}}))
    camera.connect()  # the fresh world idles for one image history, as the env's does before the box
    try:
        ep = world.begin_episode(3)
        for step in range(120):
            deadline = time.monotonic() + 2.0
            while camera.frame_info.newest_index < world.synth.index - 1 and time.monotonic() < deadline:
                time.sleep(0.002)  # the camera's next tick takes the samples of this step
            np.testing.assert_array_equal(camera.read_latest(), obs["pixels"]["tactile"], err_msg=f"step {step}")
            action = expert_action(env.episode, env.world.time, 0)
            np.testing.assert_array_equal(action, expert_action(ep, world.time, 0))
            obs, *_ = env.step(action)
            world.set_targets(action)
            world.step(1 / 30)
        if tactile.get("blank"):
            assert (obs["pixels"]["tactile"] == 77).all()
        else:
            assert obs["pixels"]["tactile"][:, :, 0].std() > 2  # a real spectrogram, not a constant
    finally:
        camera.disconnect()
        drop_world("env-vs-camera")
        env.close()


def test_the_handover_ablation_gives_the_policy_the_arm_only_from_the_handover_on():
    from spectrobot_lerobot.sim.expert import Plan

    def run(policy, handover_s):
        env = ShakeSortEnv(box_spread=0, handover_s=handover_s, tactile={"width": 32})
        env.reset(seed=3)
        joints, info = [], {}
        for _ in range(360):
            obs, _, terminated, _, info = env.step(policy(env))
            joints.append(obs["agent_pos"])
            if terminated:
                break
        return np.array(joints), info

    expert = lambda env: expert_action(env.episode, env.world.time, 0)  # noqa: E731
    frozen = lambda env: np.zeros(6)  # noqa: E731 - a policy that never moves toward any bin
    reference, done = run(expert, None)
    handed, info = run(frozen, 0.5)
    handover = int(np.ceil((Plan.draw(0, 3).decision - 0.5) * 30))
    np.testing.assert_array_equal(handed[:handover - 1], reference[:handover - 1])  # the expert's arm until then
    assert np.abs(handed[handover + 15] - reference[handover + 15]).max() > 10  # the policy's from then on
    assert done["is_success"] and not info["is_success"]
    with pytest.raises(ValueError, match="handover_s=-1 is invalid"):
        ShakeSortEnvConfig(handover_s=-1)
