"""The robot's episodes under the call sequences of LeRobot 0.7's lerobot-rollout (episodic strategy), on a
CPU so busy that a short episode gets a single control step: the test_stock_loop case that wrote no label.
0.7 connects the robot last, takes its start-up observation just before the first episode, and returns to
the start pose after an episode (a reset phase without teleop) and at shutdown; 0.6 does the same with a
pause after the start-up observation (policy loading). No LeRobot is imported: these run on either."""

from __future__ import annotations

import time

import pytest

from spectrobot_lerobot.episodes import read_episodes
from spectrobot_lerobot.sim import SpectrobotSimExpert, SpectrobotSimExpertConfig, SpectrobotSimSO101
from spectrobot_lerobot.sim.robot import SpectrobotSimSO101Config

TICK = 1 / 30


def make(tmp_path) -> tuple[SpectrobotSimSO101, SpectrobotSimExpert]:
    robot = SpectrobotSimSO101(SpectrobotSimSO101Config(labels_path=tmp_path / "labels.jsonl", episode_gap_s=0.25))
    return robot, SpectrobotSimExpert(SpectrobotSimExpertConfig())


def policy_loop(robot, teleop, seconds: float, first_tick_s: float = 0.0) -> int:
    """The episodic strategy's policy loop: observation, inference, one action; the first inference (a cold
    policy on a busy CPU) takes first_tick_s. Returns the number of steps, i.e. of dataset frames."""
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        robot.get_observation()
        if steps == 0:
            time.sleep(first_tick_s)
        robot.send_action(teleop.get_action())
        steps += 1
        time.sleep(TICK)
    return steps


def return_home(robot, start: dict, actions: int) -> None:
    """return_to_initial_position: one observation, then a burst of actions (50 Hz, 50 or 150 of them)."""
    robot.get_observation()
    for _ in range(actions):
        robot.send_action(start)
        time.sleep(0.005)


def rollout(robot, teleop, episodes: int, first_tick_s: float, setup_pause_s: float) -> list[int]:
    robot.connect()
    start = {k: v for k, v in robot.get_observation().items() if k.endswith(".pos")}
    time.sleep(setup_pause_s)  # 0.6 loads the policy here; 0.7 has loaded it before connecting
    frames = []
    for k in range(episodes):
        frames.append(policy_loop(robot, teleop, 0.3, first_tick_s if k == 0 else 0.0))
        if k < episodes - 1:
            return_home(robot, start, 20)  # the reset phase without teleop, before the save
        time.sleep(0.4)  # save_episode
    return_home(robot, start, 30)  # shutdown
    robot.disconnect()
    return frames


@pytest.mark.timeout(180)
@pytest.mark.parametrize("setup_pause_s", [0.0, 0.6], ids=["lerobot07", "lerobot06"])
@pytest.mark.parametrize("first_tick_s", [0.0, 0.5], ids=["fast", "one_step"])
def test_rollout_labels_every_recorded_episode_and_no_phantom(tmp_path, setup_pause_s, first_tick_s):
    robot, teleop = make(tmp_path)
    teleop.connect()
    try:
        frames = rollout(robot, teleop, 2, first_tick_s, setup_pause_s)
    finally:
        teleop.disconnect()
    if first_tick_s:
        assert frames[0] == 1  # the case at stake: the whole episode went to the first inference
    labels = read_episodes([tmp_path / "labels.jsonl"])
    assert [e.episode for e in labels] == [0, 1]
    assert [e.steps for e in labels] == frames  # a step is a frame: neither return home is one


@pytest.mark.timeout(120)
def test_a_return_home_alone_or_a_start_up_observation_alone_is_no_episode(tmp_path):
    robot, teleop = make(tmp_path)
    robot.connect()
    start = {k: v for k, v in robot.get_observation().items() if k.endswith(".pos")}
    time.sleep(0.3)
    return_home(robot, start, 30)
    time.sleep(0.3)
    robot.get_observation()
    robot.disconnect()
    assert not (tmp_path / "labels.jsonl").exists()
