"""`source: sim_world`: the tactile sensor on the simulated gripper, fed by the world, as a Source.

The camera stays the ordinary spectrobot camera; this source only listens to the world's samples. Its
reader thread also keeps the world in step with the wall clock, so the robot's tactile stream is real
time even between the robot's own calls.
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping
from typing import Any

import numpy as np

from ..errors import SourceConfigError
from ..sources.base import ChannelInfo, Source, SourceSpec
from .world import World, get_world


class SimWorldSource(Source):
    kind = "sim_world"
    poll_interval_s = 0.005

    @classmethod
    def spec_for(cls, settings: Mapping[str, Any]) -> tuple[SourceSpec, str | int, dict[str, Any]]:
        name = settings.get("connection") or "default"
        options = {"sample_rate": float(settings.get("sample_rate", 20_000.0)), "seed": int(settings.get("seed", 0))}
        return SourceSpec("sim_world", name, options), settings.get("channel", 0), {}

    @classmethod
    def settings_problems(cls, settings: Mapping[str, Any]) -> list[str]:
        if str(settings.get("channel", 0)) not in ("0", "gripper"):
            return [f"channel={settings.get('channel')!r} is invalid for source='sim_world': the simulated "
                    "gripper has one sensor, channel 0 ('gripper')"]
        return []

    def _connect(self) -> None:
        self.world: World = get_world(self.spec.address, int(self.spec.options["seed"]),
                                      float(self.spec.options["sample_rate"]))
        self.world.add_listener(self._on_samples)

    def _disconnect(self) -> None:
        self.world.remove_listener(self._on_samples)

    def _on_samples(self, samples: np.ndarray, first_index: int, t0: float) -> None:
        if len(samples):
            self._publish(0, samples, first_index, t0, self.world.sample_rate)

    def _add_channel(self, channel: str | int, options: Mapping[str, Any]) -> ChannelInfo:
        if str(channel) not in ("0", "gripper"):
            raise SourceConfigError(f"channel={channel!r}: the simulated gripper has one sensor, channel 0")
        return ChannelInfo(key=0, name="gripper", sample_rate=self.world.sample_rate, unit="g")

    def _remove_channel(self, key: Hashable) -> None:
        pass

    def _poll(self) -> None:
        self.world.sync()
        self._stop.wait(self.poll_interval_s)
