"""`--env.type=spectrobot_shake_sort`: the same world as a gymnasium env, for `lerobot-eval`.

Observations match what `lerobot-record` writes for the simulated robot (`pixels: {top, tactile}`,
`agent_pos` = the six joint positions) so a policy trained on a recorded dataset evaluates without
renaming. The tactile image is made from the world's sensor samples, stepped in simulated time, by the
camera's own `FrameMaker` with the camera settings of `tactile` (the blank ablation included). Before
each box appears the world idles for one image history, as the recording camera's does before connect, so
the first frame shows a full history as in the dataset.

Episodes are held out by default: the episode of reset seed s is `s - seed_base` (`--env.seed_base`,
default 0), and lerobot-eval's reset seeds are `seed, seed + 1, ...` (its `--seed`, 1000 by default), so a
default eval plays episodes 1000, 1001, ..., while `spectrobot-sim-dataset` writes episodes 0.. (keep
datasets under 1000 episodes, or evaluate with a larger `--seed`). The box's content and pose follow from
that number. Labels carry the seed too, which `spectrobot-report` matches against eval_info.json.

`handover_s` (off by default) is an ablation that isolates the tactile decision: the expert (the
demonstrator of `expert_seed`, as in the dataset) drives the arm until `handover_s` before its carry would
start, and the policy's actions drive it from then on: the bin is the policy's choice, made from what the
tactile image holds at the handover, and so is everything after it. The policy is queried at every step
either way (lerobot-eval does not know); only which actions reach the arm changes.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_IMAGES, OBS_STATE

from ..checks import number_problem
from ..config import SpectrobotCameraConfig, camera_config
from ..episodes import write_episode
from ..errors import CameraConfigError
from ..frames import FrameMaker
from .expert import Plan, expert_action
from .world import JOINTS, World

GYM_ID = "gym_spectrobot_shake_sort/ShakeSort-v0"
EVAL_SEED = 1000  # lerobot-eval's default --seed: its first episode's reset seed, the first held-out episode
TASK = "Pick up the box, shake it, and put it in the bin for its content"


def sim_camera(tactile: dict | None) -> SpectrobotCameraConfig:
    """The simulated gripper's camera config from `--env.tactile`-style settings (source: {type: sim_world})."""
    camera = camera_config(tactile, default_source="sim_world")
    if camera.source.type != "sim_world":
        raise CameraConfigError(f"source.type={camera.source.type!r} is invalid here: the simulated gripper's "
                                "sensor is source type 'sim_world'")
    return camera


class ShakeSortEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, fps: int = 30, world_seed: int = 0, tactile: dict | None = None, top_height: int = 96,
                 top_width: int = 128, labels_path: str | None = None, episode_length: int | None = None,
                 render_mode: str = "rgb_array", seed_base: int = 0, box_spread: float = 1.0,
                 handover_s: float | None = None, expert_seed: int = 0) -> None:
        self.fps = int(fps)
        self.episode_length = episode_length  # TimeLimit truncates; we only need it to log the episode
        self.metadata = {**self.metadata, "render_fps": self.fps}
        self.render_mode = render_mode
        self.world_seed = int(world_seed)
        self.seed_base = int(seed_base)
        self.box_spread = float(box_spread)
        self.handover_s = None if handover_s is None else float(handover_s)
        self.expert_seed = int(expert_seed)
        self.camera = sim_camera(tactile)
        self.settings = self.camera.spectrogram_settings()
        self.top_shape = (int(top_height), int(top_width), 3)
        self.labels_path = labels_path
        self.task = "shake_sort"
        self.task_description = TASK
        pixels = {
            "top": gym.spaces.Box(0, 255, self.top_shape, np.uint8),
            "tactile": gym.spaces.Box(0, 255, (self.camera.height, self.camera.width, 3), np.uint8),
        }
        self.observation_space = gym.spaces.Dict({
            "pixels": gym.spaces.Dict(pixels),
            "agent_pos": gym.spaces.Box(-180.0, 180.0, (len(JOINTS),), np.float32),
        })
        self.action_space = gym.spaces.Box(-180.0, 180.0, (len(JOINTS),), np.float32)
        self.world: World | None = None
        self._episode_index = 0
        self._seed: int | None = None
        self._handover_at: float | None = None
        self._steps = 0
        self._logged = True

    def _observation(self) -> dict[str, Any]:
        assert self.world is not None
        return {
            "pixels": {"top": self.world.render_top(*self.top_shape[:2]), "tactile": self.frames.image()},
            "agent_pos": self.world.joints().astype(np.float32),
        }

    def _advance(self, dt: float) -> None:
        assert self.world is not None
        first = self.world.synth.index
        self.frames.push(self.world.step(dt), first)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if self.world is not None and self._steps:
            self._log()  # ended without a delivery (truncated)
        if seed is not None:  # lerobot-eval's seeds count up from seed_base; smaller seeds are episode numbers
            self._episode_index = int(seed) - self.seed_base if seed >= self.seed_base else int(seed)
        self._seed = None if seed is None else int(seed)
        self.world = World(self.world_seed, self.camera.sample_rate, self.box_spread, stream=self._episode_index + 1)
        self.frames = FrameMaker(self.camera, "g", "spectrobot_shake_sort")
        self._advance(self.settings.seconds)  # idle at home: a full tactile history, as when recording
        self.episode = self.world.begin_episode(self._episode_index)
        self._handover_at = (None if self.handover_s is None else  # world time the policy takes over
                             self.episode.start_time + Plan.draw(self.expert_seed, self.episode.index).decision
                             - self.handover_s)
        self._episode_index += 1
        self._logged = False
        self._steps = 0
        return self._observation(), {"is_success": False, "content": self.episode.content}

    def step(self, action):
        assert self.world is not None
        if self._handover_at is not None and self.world.time < self._handover_at - 1e-9:
            action = expert_action(self.episode, self.world.time, self.expert_seed)  # before the handover
        self.world.set_targets(np.asarray(action, dtype=np.float64))
        self._advance(1.0 / self.fps)
        self._steps += 1
        ep = self.episode
        terminated = ep.released
        info = {"is_success": ep.success, "content": ep.content, "delivered": ep.delivered}
        if terminated or (self.episode_length is not None and self._steps >= self.episode_length):
            self._log()
        return self._observation(), float(ep.success), terminated, False, info

    def _log(self) -> None:
        if self.labels_path and not self._logged:
            ep = self.episode
            write_episode(self.labels_path, episode=ep.index, true=ep.content, chosen=ep.delivered, success=ep.success,
                          seed=self._seed, steps=self._steps, lifted=ep.lifted, peak_g=ep.peak_g)
            self._logged = True

    def render(self) -> np.ndarray:
        assert self.world is not None
        return self.world.render_top(192, 256)

    def close(self) -> None:
        self.world = None


if GYM_ID not in gym.registry:
    gym.register(id=GYM_ID, entry_point="spectrobot_lerobot.sim.env:ShakeSortEnv")


@EnvConfig.register_subclass("spectrobot_shake_sort")
@dataclass
class ShakeSortEnvConfig(EnvConfig):
    task: str | None = "ShakeSort-v0"
    fps: int = 30
    episode_length: int = 420  # steps: 14 s, room for the demonstrated 9-11 s to the release
    world_seed: int = 0
    seed_base: int = 0  # episode number = reset seed - seed_base: lerobot-eval's default seed plays 1000..
    box_spread: float = 1.0  # where boxes appear: 1 anywhere in their area, 0 always at its centre
    # ablation: the expert drives until this long (s) before its carry starts, the policy from then on
    handover_s: float | None = None
    expert_seed: int = 0  # the demonstrator driving before the handover (the dataset's --expert_seed)
    tactile: dict[str, Any] = field(default_factory=dict)  # the tactile camera's settings, as in --robot.cameras
    top_height: int = 96
    top_width: int = 128
    labels_path: Path | None = None  # JSON Lines per episode (spectrobot_lerobot.episodes)
    features: dict[str, PolicyFeature] = field(default_factory=dict)
    features_map: dict[str, str] = field(default_factory=lambda: {
        ACTION: ACTION,
        "agent_pos": OBS_STATE,
        "pixels/top": f"{OBS_IMAGES}.top",
        "pixels/tactile": f"{OBS_IMAGES}.tactile",
    })

    def __post_init__(self) -> None:
        if self.handover_s is not None and (msg := number_problem("handover_s", self.handover_s, 0, 10, unit="s")):
            raise ValueError(f"Invalid spectrobot_shake_sort env config: {msg} before the carry")
        cam = sim_camera(self.tactile)  # validates the settings now
        self.features = {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(len(JOINTS),)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(len(JOINTS),)),
            "pixels/top": PolicyFeature(type=FeatureType.VISUAL, shape=(self.top_height, self.top_width, 3)),
            "pixels/tactile": PolicyFeature(type=FeatureType.VISUAL, shape=(cam.height, cam.width, 3)),
        }

    @property
    def package_name(self) -> str:
        return "gym_spectrobot_shake_sort"

    @property
    def gym_kwargs(self) -> dict:
        return {
            "fps": self.fps,
            "world_seed": self.world_seed,
            "seed_base": self.seed_base,
            "box_spread": self.box_spread,
            "handover_s": self.handover_s,
            "expert_seed": self.expert_seed,
            "tactile": dict(self.tactile),
            "top_height": self.top_height,
            "top_width": self.top_width,
            "labels_path": str(self.labels_path) if self.labels_path else None,
            "episode_length": self.episode_length,
            "max_episode_steps": self.episode_length,
        }
