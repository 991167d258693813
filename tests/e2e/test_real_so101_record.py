"""LeRobot's own record() with the stock so101_follower / so101_leader and a spectrobot tactile camera.

Only the Feetech motor bus (the layer that needs an arm on a USB port) is replaced by an in-memory fake;
the robot, teleoperator, camera, dataset and video encoding are LeRobot's and ours, unchanged.
"""

from __future__ import annotations

import json

import draccus
import numpy as np
import pytest
from fake_feetech import FakeFeetechBus


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_stock_record_with_so101_writes_the_tactile_stream(tmp_path, monkeypatch):
    import lerobot.robots.so_follower.so_follower as follower
    import lerobot.teleoperators.so_leader.so_leader as leader
    from lerobot.scripts.lerobot_record import RecordConfig, record
    from lerobot.utils.import_utils import register_third_party_plugins

    register_third_party_plugins()  # what lerobot-record does before it parses: the spectrobot camera registers
    monkeypatch.setattr(follower, "FeetechMotorsBus", FakeFeetechBus)
    monkeypatch.setattr(leader, "FeetechMotorsBus", FakeFeetechBus)
    root = tmp_path / "so101"
    cfg = draccus.parse(RecordConfig, args=[
        "--robot.type=so101_follower", "--robot.port=/dev/fake-follower", "--robot.id=follower",
        f"--robot.calibration_dir={tmp_path / 'cal'}",
        "--robot.cameras={tactile: {type: spectrobot}}",
        "--teleop.type=so101_leader", "--teleop.port=/dev/fake-leader", "--teleop.id=leader",
        f"--teleop.calibration_dir={tmp_path / 'cal'}",
        "--dataset.repo_id=local/so101_tactile", f"--dataset.root={root}", "--dataset.push_to_hub=false",
        "--dataset.single_task=shake", "--dataset.num_episodes=1", "--dataset.episode_time_s=3",
        "--dataset.reset_time_s=0", "--dataset.fps=30", "--play_sounds=false",
    ])
    dataset = record(cfg)

    info = json.loads((root / "meta" / "info.json").read_text())
    tactile = info["features"]["observation.images.tactile"]
    assert tactile["dtype"] == "video" and tactile["shape"] == [224, 224, 3]
    # 3 s at 30 fps is 90 frames; LeRobot's loop records fewer on a busy host (17-28 Hz seen beside the suite)
    assert info["total_episodes"] == 1 and info["total_frames"] >= 30
    frame = dataset[info["total_frames"] - 1]["observation.images.tactile"]  # (3, 224, 224) float in [0, 1]
    grey = (frame.numpy() * 255).round()
    assert grey.shape == (3, 224, 224) and grey.max() > 100 and grey.mean() > 10  # a live spectrogram
    actions = np.stack([dataset[i]["action"].numpy() for i in range(0, info["total_frames"], 10)])
    assert actions.std(axis=0).min() > 1.0  # the (fake) leader moved and its positions were recorded
