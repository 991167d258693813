"""`--teleop.type=spectrobot_sim_expert`: the scripted demonstrator as a LeRobot Teleoperator.

It drives the simulated SO-101 of the same world (it knows the hidden content, as the paper's human
operator did); its actions are joint-position targets named like the SO-101 leader's.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

from lerobot.teleoperators.config import TeleoperatorConfig
from lerobot.teleoperators.teleoperator import Teleoperator

from ..errors import DeviceAlreadyConnectedError, DeviceNotConnectedError
from .expert import expert_action
from .world import JOINTS, World, peek_world


@TeleoperatorConfig.register_subclass("spectrobot_sim_expert")
@dataclass(kw_only=True)
class SpectrobotSimExpertConfig(TeleoperatorConfig):
    world: str = "default"  # the robot's `world`
    seed: int = 0  # style variation seed (timing, shake, grasp point)


class SpectrobotSimExpert(Teleoperator):
    config_class = SpectrobotSimExpertConfig
    name = "spectrobot_sim_expert"

    def __init__(self, config: SpectrobotSimExpertConfig) -> None:
        super().__init__(config)
        self.config = config
        self._connected = False

    @cached_property
    def action_features(self) -> dict[str, type]:
        return {f"{j}.pos": float for j in JOINTS}

    @cached_property
    def feedback_features(self) -> dict[str, type]:
        return {}

    @property
    def is_connected(self) -> bool:
        return self._connected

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
        self._connected = True

    def _world(self) -> World:
        world = peek_world(self.config.world)
        if world is None:
            raise DeviceNotConnectedError(
                f"{self}: no simulated world {self.config.world!r}; the expert drives a "
                "spectrobot_sim_so101 robot, whose --robot.world must match --teleop.world")
        return world

    def get_action(self) -> dict[str, Any]:
        if not self._connected:
            raise DeviceNotConnectedError(f"{self} is not connected")
        world = self._world()
        with world.lock:
            q = expert_action(world.episode, world.time, self.config.seed)
        return {f"{j}.pos": float(v) for j, v in zip(JOINTS, q, strict=True)}

    def send_feedback(self, feedback: dict[str, Any]) -> None:
        pass

    def disconnect(self) -> None:
        if not self._connected:
            raise DeviceNotConnectedError(f"{self} is not connected")
        self._connected = False
