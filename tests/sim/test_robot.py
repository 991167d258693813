"""The simulated SO-101 robot and the expert teleoperator, with an ordinary spectrobot camera on sim_world;
episodes inferred from LeRobot's control loops, one label per episode, numbered as the dataset numbers them."""

from __future__ import annotations

import gc
import logging
import subprocess
import sys
import time

import pytest

from spectrobot_lerobot import SpectrobotCamera
from spectrobot_lerobot.config import SpectrobotCameraConfig
from spectrobot_lerobot.episodes import read_episodes
from spectrobot_lerobot.sim import SpectrobotSimExpert, SpectrobotSimExpertConfig, SpectrobotSimSO101
from spectrobot_lerobot.sim.robot import SpectrobotSimSO101Config
from spectrobot_lerobot.sim.world_source import SimWorldSourceConfig
from spectrobot_lerobot.sources import open_sources
from spectrobot_lerobot.sources.simulated import SimulatedSourceConfig

FPS = 30


def make(tmp_path, gap: float = 0.25, **cams) -> tuple[SpectrobotSimSO101, SpectrobotSimExpert]:
    robot = SpectrobotSimSO101(SpectrobotSimSO101Config(cameras=cams, labels_path=tmp_path / "labels.jsonl",
                                                        episode_gap_s=gap))
    return robot, SpectrobotSimExpert(SpectrobotSimExpertConfig())


def control_loop(robot, teleop, seconds: float, steps: list[int] | None = None) -> dict:
    """LeRobot's record/rollout loop: observation, action, sleep to the next tick. Each step adds 1 to
    steps[-1], so a caller knows how many control steps a loaded host actually ran."""
    obs: dict = {}
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        start = time.perf_counter()
        obs = robot.get_observation()
        robot.send_action(teleop.get_action())
        if steps is not None:
            steps[-1] += 1
        time.sleep(max(0.0, 1 / FPS - (time.perf_counter() - start)))
    return obs


@pytest.fixture
def cpu_burner():
    """Both cores busy with other work, as on a loaded lab PC."""
    procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
    yield
    for p in procs:
        p.kill()
        p.wait()


@pytest.mark.timeout(60)
def test_robot_with_expert_records_a_live_tactile_stream(tmp_path):
    robot, teleop = make(tmp_path, tactile=SpectrobotCameraConfig(source=SimWorldSourceConfig()))
    teleop.connect()
    t0 = time.perf_counter()
    robot.connect()
    connect_s = time.perf_counter() - t0
    try:
        # the world's idle history is made, not waited for: connect takes less than the 2.88 s it shows (a
        # fixed bound in seconds failed beside a CPU burner: 2.15 s)
        assert connect_s < robot.cameras["tactile"].spectrogram.seconds
        assert isinstance(robot.cameras["tactile"], SpectrobotCamera)
        assert open_sources() == {("sim_world", "default"): 1}  # the camera hears the robot's world
        assert set(robot.observation_features) == {*robot.action_features, "top", "tactile"}
        first = robot.get_observation()["tactile"]
        assert (first[:, :, 0].max(axis=0) > 0).all()  # the first frame shows a full history
        obs = control_loop(robot, teleop, 4.0)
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
    assert [e.episode for e in read_episodes([tmp_path / "labels.jsonl"])] == [0]


def record_like(robot, teleop, episodes: int) -> list[int]:
    """lerobot-record: episode loop, reset loop (same box), save pause; no reset after the last one.
    Returns the control steps run on each box."""
    steps: list[int] = []
    robot.connect()
    for k in range(episodes):
        steps.append(0)
        control_loop(robot, teleop, 1.0, steps)
        if k < episodes - 1:
            control_loop(robot, teleop, 0.3, steps)
        time.sleep(0.5)  # save_episode
    robot.disconnect()
    return steps


def rollout_like(robot, teleop, episodes: int) -> list[int]:
    """lerobot-rollout: an observation at start-up, a pause (policy loading), episodes with save pauses,
    then the return to the start pose (one observation, a burst of 50 Hz actions) and disconnect.
    Returns the control steps run on each box."""
    steps: list[int] = []
    robot.connect()
    start = {k: v for k, v in robot.get_observation().items() if k.endswith(".pos")}
    time.sleep(0.6)
    for _ in range(episodes):
        steps.append(0)
        control_loop(robot, teleop, 1.0, steps)
        time.sleep(0.5)
    robot.get_observation()
    for _ in range(25):
        robot.send_action(start)
        time.sleep(0.02)
    robot.disconnect()
    return steps


@pytest.mark.timeout(120)
@pytest.mark.parametrize("loop", [record_like, rollout_like], ids=["record", "rollout"])
def test_one_label_per_episode_numbered_like_the_dataset_even_under_load(tmp_path, loop, cpu_burner):
    robot, teleop = make(tmp_path)
    teleop.connect()
    try:
        ran = loop(robot, teleop, 3)
        ran += loop(robot, teleop, 1)  # reconnecting starts the numbering again, as a new dataset would
    finally:
        teleop.disconnect()
    labels = read_episodes([tmp_path / "labels.jsonl"])
    assert [e.episode for e in labels] == [0, 1, 2, 0]
    # each label counts exactly the control steps run on its box, however few a loaded host managed: the
    # start-up observation and the return home add none
    assert [e.steps for e in labels] == ran


def return_home(robot, start: dict) -> None:
    """lerobot-rollout's return to the start pose: one observation, then a burst of 50 Hz actions."""
    robot.get_observation()
    for _ in range(25):
        robot.send_action(start)
        time.sleep(0.02)


@pytest.mark.timeout(60)
def test_a_return_home_ends_the_box_even_right_after_a_one_step_episode(tmp_path):
    """torch.compile spends a short first episode on its first inference: one step, a quick save (no pause),
    the return home, the next episode. The two are two boxes, as they are two episodes in the dataset."""
    robot, teleop = make(tmp_path, gap=0.75)
    teleop.connect()
    robot.connect()
    try:
        start = {k: v for k, v in robot.get_observation().items() if k.endswith(".pos")}
        robot.send_action(teleop.get_action())  # the one-step episode (the observation above opened it)
        return_home(robot, start)  # at once: saving one frame takes less than episode_gap_s
        steps = [0]
        control_loop(robot, teleop, 1.0, steps)
    finally:
        robot.disconnect()
        teleop.disconnect()
    labels = read_episodes([tmp_path / "labels.jsonl"])
    assert [(e.episode, e.steps) for e in labels] == [(0, 1), (1, steps[0])]


def test_full_garbage_collections_run_between_episodes_not_inside_them(tmp_path):
    """Python's automatic full collection scans the whole process (0.41-0.58 s in lerobot-rollout): connect()
    and a return home collect and freeze what survives, so an episode's collections scan only its own
    objects; a control step freezes nothing new; disconnect() unfreezes."""
    robot, teleop = make(tmp_path, gap=0.75)
    teleop.connect()
    robot.connect()
    try:
        frozen = gc.get_freeze_count()
        assert frozen > 0
        start = {k: v for k, v in robot.get_observation().items() if k.endswith(".pos")}
        kept = [[] for _ in range(1000)]  # tracked objects that outlive the episode
        control_loop(robot, teleop, 0.3)
        assert gc.get_freeze_count() <= frozen  # nothing new frozen inside the episode (some frozen ones freed)
        robot.get_observation()
        return_home(robot, start)
        assert gc.get_freeze_count() > frozen + len(kept) // 2  # the return home froze what the episode kept
    finally:
        robot.disconnect()
        teleop.disconnect()
    assert gc.get_freeze_count() == 0


def test_a_robot_reconnects_to_the_same_world_its_camera_hears(tmp_path):
    robot, teleop = make(tmp_path, tactile=SpectrobotCameraConfig(source=SimWorldSourceConfig(), width=32))
    teleop.connect()
    try:
        for _ in range(2):
            robot.connect()
            source = robot.cameras["tactile"]._source
            assert source.world is robot.world  # one world: the robot's motion is what the camera hears
            control_loop(robot, teleop, 0.2)
            robot.disconnect()
    finally:
        if robot.is_connected:
            robot.disconnect()
        teleop.disconnect()


def stall_reader_once(source, seconds: float) -> None:
    """The source's next read takes `seconds`: its reader thread stalls, as a starved process's does."""
    poll = source._poll

    def stalled() -> None:
        source._poll = poll
        source._stop.wait(seconds)

    source._poll = stalled


def test_an_observation_after_a_stall_gets_the_next_frame_not_the_stale_one(tmp_path, caplog):
    robot, teleop = make(tmp_path, tactile=SpectrobotCameraConfig(source=SimWorldSourceConfig(), width=32))
    teleop.connect()
    robot.connect()
    try:
        cam = robot.cameras["tactile"]
        control_loop(robot, teleop, 0.2)
        stall_reader_once(cam._source, 1.0)
        time.sleep(0.6)  # the newest frame is now older than read_latest's 500 ms
        stale = cam.frame_info
        with caplog.at_level(logging.WARNING, logger="spectrobot_lerobot.sim.robot"):
            obs = robot.get_observation()
        info = cam.frame_info
        assert info.frame > stale.frame and info.newest_index > stale.newest_index
        assert (obs["tactile"] == cam.read_latest()).all()  # the frame handed out is the new one
        warned = [r.getMessage() for r in caplog.records]
        assert len(warned) == 1 and "reader thread has not finished a read" in warned[0]
        control_loop(robot, teleop, 0.2)  # and the loop goes on, with every sample of the stall
        assert cam.frame_info.lost_samples == 0 and cam.frame_info.discontinuities == 0
        with caplog.at_level(logging.WARNING, logger="spectrobot_lerobot.sim.robot"):
            robot.disconnect()
        assert "1 observations found a stale camera frame" in caplog.records[-1].getMessage()
    finally:
        if robot.is_connected:
            robot.disconnect()
        teleop.disconnect()


def test_an_observation_of_a_silent_sensor_still_raises_within_the_read_bound(tmp_path):
    robot, _ = make(tmp_path, tactile=SpectrobotCameraConfig(source=SimWorldSourceConfig(), width=32))
    robot.connect()
    try:
        source = robot.cameras["tactile"]._source
        source._poll = lambda: source._stop.wait(0.01)  # the reader runs, and hands on nothing
        time.sleep(0.6)
        t0 = time.perf_counter()
        with pytest.raises(TimeoutError, match="no new frame within 1000 ms") as raised:
            robot.get_observation()
        assert time.perf_counter() - t0 < 2.0
        assert "stopped delivering" in str(raised.value.__cause__)
    finally:
        robot.disconnect()


@pytest.mark.parametrize("source, warned", [(SimWorldSourceConfig(), False), (SimulatedSourceConfig(), True)])
def test_a_tactile_camera_that_does_not_hear_the_box_is_warned_about_at_connect(tmp_path, caplog, source, warned):
    robot, _ = make(tmp_path, tactile=SpectrobotCameraConfig(source=source, width=32))
    with caplog.at_level(logging.WARNING, logger="spectrobot_lerobot.sim.robot"):
        robot.connect()
        robot.disconnect()
    lines = [r.getMessage() for r in caplog.records if "does not hear the box" in r.getMessage()]
    assert lines == ([f"spectrobot: camera 'tactile' on {robot} has source type 'simulated', which does not hear "
                      "the box; the gripper's sensor is source: {type: sim_world}"] if warned else [])


def test_expert_without_its_robot_says_which_world_is_missing():
    teleop = SpectrobotSimExpert(SpectrobotSimExpertConfig(world="nowhere"))
    teleop.connect()
    with pytest.raises(ConnectionError, match="nowhere"):
        teleop.get_action()
    teleop.disconnect()
