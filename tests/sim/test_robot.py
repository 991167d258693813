"""The simulated SO-101 robot and the expert teleoperator, with an ordinary spectrobot camera on sim_world."""

from __future__ import annotations

import time

import pytest

from spectrobot_lerobot import SpectrobotCamera
from spectrobot_lerobot.config import SpectrobotCameraConfig
from spectrobot_lerobot.episodes import read_episodes
from spectrobot_lerobot.sim import SpectrobotSimExpert, SpectrobotSimExpertConfig, SpectrobotSimSO101
from spectrobot_lerobot.sim.robot import SpectrobotSimSO101Config
from spectrobot_lerobot.sources import open_sources


@pytest.mark.timeout(60)
def test_robot_with_expert_records_a_live_tactile_stream(tmp_path):
    labels = tmp_path / "labels.jsonl"
    robot = SpectrobotSimSO101(SpectrobotSimSO101Config(
        cameras={"tactile": SpectrobotCameraConfig(source="sim_world")}, labels_path=labels, episode_gap_s=0.25))
    teleop = SpectrobotSimExpert(SpectrobotSimExpertConfig())
    teleop.connect()
    robot.connect()
    try:
        assert isinstance(robot.cameras["tactile"], SpectrobotCamera)
        assert open_sources() == {("sim_world", "default"): 1}  # the camera hears the robot's world
        assert set(robot.observation_features) == {*robot.action_features, "top", "tactile"}
        start = time.monotonic()
        frames = []
        while time.monotonic() - start < 4.0:
            obs = robot.get_observation()
            robot.send_action(teleop.get_action())
            frames.append(obs["tactile"])
            time.sleep(1 / 30)
        assert obs["top"].shape == (96, 128, 3) and obs["tactile"].shape == (224, 224, 3)
        assert robot.world.episode.held  # the expert has grasped the box by now
        info = robot.cameras["tactile"].frame_info
        assert info.lost_samples == 0 and info.newest_index > 3.5 * 20_000
        time.sleep(0.4)  # a pause like lerobot-record's save: the next observation puts a new box down
        robot.get_observation()
        assert robot.world.episode.index == 1
    finally:
        robot.disconnect()
        teleop.disconnect()
    assert open_sources() == {}
    assert [e.episode for e in read_episodes([labels])] == [0]


def test_expert_without_its_robot_says_which_world_is_missing():
    teleop = SpectrobotSimExpert(SpectrobotSimExpertConfig(world="nowhere"))
    teleop.connect()
    with pytest.raises(ConnectionError, match="nowhere"):
        teleop.get_action()
    teleop.disconnect()
