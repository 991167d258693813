"""An in-memory stand-in for LeRobot's FeetechMotorsBus: the one layer of a real SO-101 that needs
hardware. Goal positions become present positions at once; a leader arm's positions follow a slow
sine so recorded actions move."""

from __future__ import annotations

import contextlib
import math
import time
from typing import Any


class FakeFeetechBus:
    def __init__(self, port: str, motors: dict, calibration: dict | None = None, **_: Any) -> None:
        self.port = port
        self.motors = motors
        self.calibration = calibration or {}
        self.is_connected = False
        self.positions = {name: 0.0 for name in motors}
        self.goal_writes = 0
        self._t0 = time.monotonic()
        self.moving = "leader" in port

    @property
    def is_calibrated(self) -> bool:
        return True

    def connect(self, handshake: bool = True) -> None:
        self.is_connected = True

    def disconnect(self, disable_torque: bool = True) -> None:
        self.is_connected = False

    def write_calibration(self, calibration: dict, cache: bool = True) -> None:
        self.calibration = calibration

    def configure_motors(self, *args: Any, **kwargs: Any) -> None:
        pass

    def write(self, data_name: str, motor: str, value: Any, **kwargs: Any) -> None:
        pass

    def enable_torque(self, *args: Any, **kwargs: Any) -> None:
        pass

    def disable_torque(self, *args: Any, **kwargs: Any) -> None:
        pass

    @contextlib.contextmanager
    def torque_disabled(self, *args: Any, **kwargs: Any):
        yield

    def sync_read(self, data_name: str, motors: Any = None, **kwargs: Any) -> dict[str, float]:
        if not self.is_connected:
            raise ConnectionError(f"{self.port} is not connected")
        if self.moving:
            t = time.monotonic() - self._t0
            return {name: 20.0 * math.sin(2 * math.pi * 0.5 * t + i) for i, name in enumerate(self.motors)}
        return dict(self.positions)

    def sync_write(self, data_name: str, values: dict[str, float], **kwargs: Any) -> None:
        if data_name == "Goal_Position":
            self.positions.update(values)
            self.goal_writes += 1
