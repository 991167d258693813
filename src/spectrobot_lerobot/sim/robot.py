"""`--robot.type=spectrobot_sim_so101`: the simulated SO-101 as a LeRobot Robot.

Six `<joint>.pos` features as on the real SO-101, a rendered `top` camera, and whatever `cameras` are
configured (the tactile one: `{tactile: {type: spectrobot, source: {type: sim_world}}}`).

Episodes. The robot cannot see LeRobot's episodes, so it infers them from the control loop: a new box is
put on the table at the first observation after `connect()`, and at the first observation that comes more
than `episode_gap_s` after the last action (inside a control loop that gap is one tick, however slow the
policy, which runs between observation and action; between episodes lerobot-record and lerobot-rollout
stop to save the episode). A box counts as an episode only if the control loop ran on it: at least
`MIN_EPISODE_STEPS` control steps, an observation followed by exactly one action before the next one (the
control loops of lerobot-record and lerobot-rollout, 0.6 and 0.7, send one action per observation and
record one frame per step). So the observation lerobot-rollout takes at start-up (no action) and its
returns to the start pose (one observation, then a burst of actions) make no episode, while an episode of a
single step (a cold policy on a busy CPU, or torch.compile, can spend a short `episode_time_s` on its first
inference) counts. A return to the start pose also ends the box (lerobot-rollout returns between episodes,
and saving a one-frame episode takes less than `episode_gap_s`). The numbers of the counted boxes are the
dataset's episode numbers 0, 1, 2, ... (a box that does not count is replaced by the next one under the
same number: same pose, same content). `auto_next_s` (off by
default) also starts a new box once the previous one has been released that long, for free-running use.
Each counted box's content and fate are appended to `labels_path`.
"""

from __future__ import annotations

import gc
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
from ..sources.base import DEFAULT_SAMPLE_RATE
from .world import JOINTS, World, drop_world, get_world

log = logging.getLogger(__name__)
MIN_EPISODE_STEPS = 1  # control steps (one observation, then one action) that make a box an episode


def settle_garbage() -> None:
    """A full garbage collection now, and what survives it frozen out of the later ones (gc.freeze), until the
    next call. Python's automatic full collections scan every object of the process (LeRobot's, torch's, the
    policy's, torch.compile's): 0.41-0.58 s each in lerobot-rollout here, a dozen control ticks lost whenever
    one lands inside an episode. Called where no episode is being timed (connect, a return to the start
    pose); unfreezing first lets this collection free what became garbage since the last one."""
    gc.unfreeze()
    gc.collect()
    gc.freeze()


@RobotConfig.register_subclass("spectrobot_sim_so101")
@dataclass(kw_only=True)
class SpectrobotSimSO101Config(RobotConfig):
    cameras: dict[str, CameraConfig] = field(default_factory=dict)
    world: str = "default"  # tactile cameras with source: {type: sim_world, world: <world>} hear this world
    seed: int = 0
    sample_rate: float = DEFAULT_SAMPLE_RATE  # the gripper sensor's rate; the tactile camera must use the same
    box_spread: float = 1.0  # where boxes appear: 1 anywhere in their area, 0 always at its centre
    top_height: int = 96
    top_width: int = 128
    episode_gap_s: float = 0.75  # action -> next observation pause that starts a new box (saving: ~2 s)
    auto_next_s: float | None = None
    labels_path: Path | None = None  # JSON Lines, one object per box (see spectrobot_lerobot.episodes)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.top_height <= 0 or self.top_width <= 0:
            raise ValueError(f"top_height={self.top_height}, top_width={self.top_width}: must be positive")
        if not 0.0 <= self.box_spread <= 1.0:
            raise ValueError(f"box_spread={self.box_spread!r} is invalid: allowed 0 (always the centre) .. 1")
        if self.episode_gap_s <= 0:
            raise ValueError(f"episode_gap_s={self.episode_gap_s!r} is invalid: it must be > 0 s")


class SpectrobotSimSO101(Robot):
    config_class = SpectrobotSimSO101Config
    name = "spectrobot_sim_so101"

    def __init__(self, config: SpectrobotSimSO101Config) -> None:
        super().__init__(config)
        self.config = config
        self.world: World | None = None  # the named world, held from connect() to disconnect()
        self.cameras = make_cameras_from_configs(config.cameras)
        self._connected = False
        self._reset_episodes()

    def __str__(self) -> str:
        return f"{self.name} (world {self.config.world!r})"

    def _reset_episodes(self) -> None:
        self._last_action: float | None = None
        self._done_since: float | None = None
        self._observed = False  # an observation is open: the actions since it are counted
        self._actions = 0  # actions since the open observation
        self._returned = False  # a burst of actions (a return to the start pose) ended the box
        self._steps = 0  # control steps on the current box: observations followed by exactly one action
        self._episodes = 0  # boxes counted as episodes so far: the next one's number
        self._stale_frames = 0  # observations whose newest camera frame had gone stale (a stalled process)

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
        settle_garbage()  # before any stream runs: a collection holds the GIL, and the camera's frames would age
        # the world first: the tactile cameras' sim_world source finds it by name
        self.world = get_world(self.config.world, self.config.seed, self.config.sample_rate, self.config.box_spread)
        self.world.reset_arm()
        connected = []
        try:
            for cam in self.cameras.values():
                cam.connect()
                connected.append(cam)
        except BaseException:
            for cam in connected:
                cam.disconnect()
            self.world = None
            drop_world(self.config.world)
            raise
        self._connected = True
        self._reset_episodes()
        self._warn_blind_cameras()

    def _warn_blind_cameras(self) -> None:
        """A spectrobot camera whose source is not the world's sensor records a signal that ignores the box
        (`source: {type: simulated}` streams a fixed test signal): legal, but rarely what was meant."""
        for name, cam in self.config.cameras.items():
            source = getattr(getattr(cam, "source", None), "type", None)
            if getattr(cam, "type", None) == "spectrobot" and source not in (None, "sim_world"):
                log.warning("spectrobot: camera %r on %s has source type %r, which does not hear the box; the "
                            "gripper's sensor is source: {type: sim_world}", name, self, source)

    def _require_world(self) -> World:
        if not self._connected or self.world is None:
            raise DeviceNotConnectedError(f"{self} is not connected")
        return self.world

    def _close_step(self) -> None:
        """Settle the open observation: followed by exactly one action it was a control step; followed by
        none (a start-up observation) or by a burst (a return to the start pose) it was not."""
        if self._observed and self._actions == 1:
            self._steps += 1
        elif self._observed and self._actions > 1:
            self._returned = True
        self._observed = False
        self._actions = 0

    def _new_box_if_due(self, world: World) -> None:
        """Start a new box after a pause (or a finished one, with auto_next_s), and drive the world to now."""
        now = time.monotonic()
        ep = world.episode
        pause = None if self._last_action is None else now - self._last_action
        if pause is not None and pause > 0.1:
            log.debug("%s: %.2f s between the last action and this observation", self, pause)
        paused = pause is None or pause >= self.config.episode_gap_s
        if ep is not None and ep.released and self._done_since is None:
            self._done_since = now
        auto = self.config.auto_next_s
        finished = auto is not None and self._done_since is not None and now - self._done_since >= auto
        if ep is None or paused or finished or self._returned:
            self._finish_episode(world)
            world.begin_episode(self._episodes)
            self._done_since = None
            self._returned = False
            self._steps = 0
        world.sync()

    def _finish_episode(self, world: World) -> None:
        """Label the current box if the control loop ran on it; its number is then used up."""
        ep = world.episode
        if ep is None or self._steps < MIN_EPISODE_STEPS:
            return
        if self.config.labels_path is not None:
            write_episode(self.config.labels_path, episode=self._episodes, true=ep.content, chosen=ep.delivered,
                          success=ep.success, steps=self._steps, lifted=ep.lifted, peak_g=ep.peak_g)
        self._episodes += 1

    def get_observation(self) -> dict[str, Any]:
        world = self._require_world()
        self._close_step()  # before a new box: the last step belongs to the old one
        self._new_box_if_due(world)
        q = world.joints()
        obs: dict[str, Any] = {f"{j}.pos": float(v) for j, v in zip(JOINTS, q, strict=True)}
        obs["top"] = world.render_top(self.config.top_height, self.config.top_width)
        for key, cam in self.cameras.items():
            obs[key] = self._fresh_frame(key, cam)
        self._observed = True
        return obs

    def _fresh_frame(self, key: str, cam: Any) -> Any:
        """The camera's newest frame, or, when it has gone stale, the next one (within the camera's read()
        bound). The world runs in this process: a stall of the process (a starved host, which the record
        loop's own "running slower" warning shows) holds up the world's sensor stream as well, and its
        samples reach the camera a tick after the process runs again. That frame belongs to this
        observation; the stale one would pair old touch with new joints. A camera that stays silent still
        raises (read()'s TimeoutError, chained to the stale frame's)."""
        try:
            return cam.read_latest()
        except TimeoutError as stale:
            self._stale_frames += 1
            if self._stale_frames == 1:
                log.warning("%s: camera %r: %s; waiting for its next frame (this process stalled: further "
                            "stale frames are counted and reported at disconnect)", self, key, stale)
            try:
                return cam.read()
            except TimeoutError as silent:
                raise silent from stale

    def send_action(self, action: dict[str, Any]) -> dict[str, Any]:
        world = self._require_world()
        target = np.array([float(action[f"{j}.pos"]) for j in JOINTS])
        world.set_targets(target)
        world.sync()
        self._last_action = time.monotonic()
        if self._observed:
            self._actions += 1
            if self._actions == 2:  # a burst: a return to the start pose, between episodes
                settle_garbage()
        return {f"{j}.pos": float(v) for j, v in zip(JOINTS, target, strict=True)}

    def disconnect(self) -> None:
        world = self._require_world()
        if self._stale_frames:
            log.warning("%s: %d observations found a stale camera frame and waited for the next one (the "
                        "process stalled; see the record loop's \"running slower\" warnings)", self,
                        self._stale_frames)
        self._close_step()
        self._finish_episode(world)
        world.episode = None
        for cam in self.cameras.values():
            if cam.is_connected:
                cam.disconnect()
        self._connected = False
        self.world = None
        drop_world(self.config.world)
        gc.unfreeze()  # the process goes on: its objects are collectable again
