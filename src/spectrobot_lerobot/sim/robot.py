"""`--robot.type=spectrobot_sim_so101`: the simulated SO-101 as a LeRobot Robot.

Six `<joint>.pos` features as on the real SO-101, a rendered `top` camera, and whatever `cameras` are
configured (the tactile one: `{tactile: {type: spectrobot, source: sim_world}}`).

Episodes: the world puts a new box on the table at the first observation after connecting, and at the
first observation that comes more than `episode_gap_s` after the last action. Inside a control loop that
gap is one tick (33 ms at 30 fps, however slow the policy, which runs between observation and action);
between episodes lerobot-record and lerobot-rollout stop to save the episode (video encoding: seconds),
so each recorded episode holds exactly one box. `auto_next_s` (off by default) also starts a new box once
the previous one has been released that long, for free-running use. Each box's content and fate are
appended to `labels_path`.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
from lerobot.cameras import CameraConfig
from lerobot.cameras.utils import make_cameras_from_configs
from lerobot.robots.config import RobotConfig
from lerobot.robots.robot import Robot

from ..episodes import write_episode
from ..errors import DeviceAlreadyConnectedError, DeviceNotConnectedError
from .world import JOINTS, drop_world, get_world

log = logging.getLogger(__name__)


@RobotConfig.register_subclass("spectrobot_sim_so101")
@dataclass(kw_only=True)
class SpectrobotSimSO101Config(RobotConfig):
    cameras: dict[str, CameraConfig] = field(default_factory=dict)
    world: str = "default"  # tactile cameras with source: sim_world and connection: <world> hear this world
    seed: int = 0
    sample_rate: float = 20_000.0  # the gripper sensor's rate; the tactile camera must use the same
    top_height: int = 96
    top_width: int = 128
    episode_gap_s: float = 0.75  # action -> next observation pause that starts a new box (saving: ~2 s)
    auto_next_s: float | None = None
    labels_path: Path | None = None  # JSON Lines, one object per box (see spectrobot_lerobot.episodes)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.top_height <= 0 or self.top_width <= 0:
            raise ValueError(f"top_height={self.top_height}, top_width={self.top_width}: must be positive")
        if self.episode_gap_s <= 0:
            raise ValueError(f"episode_gap_s={self.episode_gap_s!r} is invalid: it must be > 0 s")


class SpectrobotSimSO101(Robot):
    config_class = SpectrobotSimSO101Config
    name = "spectrobot_sim_so101"

    def __init__(self, config: SpectrobotSimSO101Config) -> None:
        super().__init__(config)
        self.config = config
        self.world = get_world(config.world, config.seed, config.sample_rate)
        self.cameras = make_cameras_from_configs(config.cameras)
        self._connected = False
        self._last_action: float | None = None
        self._done_since: float | None = None

    @cached_property
    def observation_features(self) -> dict[str, Any]:
        cams = {k: (c.height, c.width, 3) for k, c in self.config.cameras.items()}
        return {**{f"{j}.pos": float for j in JOINTS}, "top": (self.config.top_height, self.config.top_width, 3),
                **cams}

    @cached_property
    def action_features(self) -> dict[str, Any]:
        return {f"{j}.pos": float for j in JOINTS}

    @property
    def is_connected(self) -> bool:
        return self._connected and all(c.is_connected for c in self.cameras.values())

    @property
    def is_calibrated(self) -> bool:
        return True

    def calibrate(self) -> None:
        pass

    def configure(self) -> None:
        pass

    def connect(self, calibrate: bool = True) -> None:
        if self._connected:
            raise DeviceAlreadyConnectedError(f"{self} is already connected")
        self.world.reset_arm()
        for cam in self.cameras.values():
            cam.connect()
        self._connected = True
        self._last_action = None

    def _new_box_if_due(self) -> None:
        """Start a new box after a pause (or a finished one, with auto_next_s), and drive the world to now."""
        now = time.monotonic()
        ep = self.world.episode
        pause = None if self._last_action is None else now - self._last_action
        if pause is not None and pause > 0.1:
            log.info("%s: %.2f s between the last action and this observation", self, pause)
        paused = pause is None or pause >= self.config.episode_gap_s
        if ep is not None and ep.released and self._done_since is None:
            self._done_since = now
        auto = self.config.auto_next_s
        finished = auto is not None and self._done_since is not None and now - self._done_since >= auto
        if ep is None or paused or finished:
            self._finish_episode()
            self.world.begin_episode()
            self._done_since = None
        self.world.sync()

    def _finish_episode(self) -> None:
        ep = self.world.episode
        ran = ep is not None and self.world.time - ep.start_time >= 1.0  # not a start that was abandoned
        if ep is not None and ran and self.config.labels_path is not None:
            write_episode(self.config.labels_path, episode=ep.index, true=ep.content, chosen=ep.delivered,
                          success=ep.success)

    def get_observation(self) -> dict[str, Any]:
        if not self._connected:
            raise DeviceNotConnectedError(f"{self} is not connected")
        self._new_box_if_due()
        q = self.world.joints()
        obs: dict[str, Any] = {f"{j}.pos": float(v) for j, v in zip(JOINTS, q, strict=True)}
        obs["top"] = self.world.render_top(self.config.top_height, self.config.top_width)
        for key, cam in self.cameras.items():
            obs[key] = cam.read_latest()
        return obs

    def send_action(self, action: dict[str, Any]) -> dict[str, Any]:
        if not self._connected:
            raise DeviceNotConnectedError(f"{self} is not connected")
        target = np.array([float(action[f"{j}.pos"]) for j in JOINTS])
        self.world.set_targets(target)
        self.world.sync()
        self._last_action = time.monotonic()
        return {f"{j}.pos": float(v) for j, v in zip(JOINTS, target, strict=True)}

    def disconnect(self) -> None:
        if not self._connected:
            raise DeviceNotConnectedError(f"{self} is not connected")
        self._finish_episode()
        self.world.episode = None
        for cam in self.cameras.values():
            if cam.is_connected:
                cam.disconnect()
        self._connected = False
        drop_world(self.config.world)
