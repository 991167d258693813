"""`source: {type: sim_world}`: the tactile sensor on the simulated gripper, fed by the world, as a Source.

The camera stays the ordinary spectrobot camera; this source only listens to the world's samples. The
world may be stepped from any thread (the robot's control loop, this source's reader); the listener only
queues the samples, and the reader thread publishes them, so that, as for every source, subscribers are fed
from one thread in stream order. The reader also keeps the world in step with the wall clock, so the
robot's tactile stream is real time even between the robot's own calls.
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Hashable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..checks import text_problem
from ..errors import SourceConfigError
from ..sources.base import ChannelInfo, Source, SourceConfig, SourceSpec, Subscription
from .world import World, get_world

GRIPPER = "gripper"


def _is_gripper(channel: Any) -> bool:
    return not isinstance(channel, bool) and str(channel) in ("0", GRIPPER)


@SourceConfig.register_subclass("sim_world")
@dataclass(kw_only=True)
class SimWorldSourceConfig(SourceConfig):
    """The simulated gripper's sensor: hears the world the `spectrobot_sim_so101` robot of `world` drives."""

    world: str = "default"  # the robot's --robot.world
    channel: int | str = 0  # the gripper has one sensor: 0 ('gripper')

    backend = "spectrobot_lerobot.sim.world_source:SimWorldSource"
    address_field = "world"

    def problems(self) -> list[str]:
        problems = super().problems()
        if not _is_gripper(self.channel):
            problems.append(f"source.channel={self.channel!r} is invalid for source type 'sim_world': the "
                            "simulated gripper has one sensor, channel 0 ('gripper')")
        if (msg := text_problem("source.world", self.world, "the robot's world name, e.g. default")) is not None:
            problems.append(msg)
        return problems

    def spec(self) -> SourceSpec:
        return SourceSpec("sim_world", self.world, {"sample_rate": float(self.sample_rate)})


class SimWorldSource(Source):
    type = "sim_world"
    poll_interval_s = 0.005

    def _connect(self) -> None:
        self.world: World = get_world(self.spec.address, sample_rate=float(self.spec.options["sample_rate"]))
        self._pending: deque[tuple[np.ndarray, int, float]] = deque()
        self._pending_lock = threading.Lock()
        self.world.add_listener(self._on_samples)

    def _disconnect(self) -> None:
        self.world.remove_listener(self._on_samples)

    def _history_fill(self, sub: Subscription, samples: int) -> None:
        """A world that has not yet produced a full image history idles (arm at rest, no box) for the
        missing time, as the sensor would have been running before the camera connected."""
        missing = samples - self.world.synth.index
        if missing > 0 and self.world.episode is None:
            self.world.idle(missing / self.world.sample_rate)

    def _on_samples(self, samples: np.ndarray, first_index: int, t0: float) -> None:
        if len(samples):
            with self._pending_lock:
                self._pending.append((samples, first_index, t0))

    def _add_channel(self, channel: str | int, options: Mapping[str, Any]) -> ChannelInfo:
        if not _is_gripper(channel):
            raise SourceConfigError(f"source.channel={channel!r}: the simulated gripper has one sensor, channel 0")
        return ChannelInfo(key=0, name=GRIPPER, sample_rate=self.world.sample_rate, unit="g")

    def _remove_channel(self, key: Hashable) -> None:
        pass

    def _poll(self) -> None:
        self.world.sync()
        with self._pending_lock:
            pending, self._pending = self._pending, deque()
        for samples, first_index, t0 in pending:
            self._publish(0, samples, first_index, t0, self.world.sample_rate)
        self._stop.wait(self.poll_interval_s)
