"""The package's exceptions, built on LeRobot's own so that stock robot code handles them as usual."""

from __future__ import annotations

from lerobot.utils.errors import DeviceAlreadyConnectedError, DeviceNotConnectedError

__all__ = [
    "DeviceAlreadyConnectedError",
    "CameraConfigError",
    "DeviceNotConnectedError",
    "SourceConfigError",
    "SourceConnectionError",
    "SourceLostError",
    "SourceSdkMissingError",
    "StreamFormatError",
]


class SourceConnectionError(DeviceNotConnectedError):
    """A device could not be opened: wrong address, nothing answering, refused settings."""


class SourceSdkMissingError(SourceConnectionError):
    """A backend's optional SDK (or its native library) is missing: the message says what to install. The one
    error for this on every backend, raised by `connect()` and by `find()` (which the finders report as
    unavailable)."""


class SourceLostError(DeviceNotConnectedError):
    """A device that was streaming stopped answering (server killed, cable pulled, port closed)."""


class CameraConfigError(ValueError):
    """A camera config (its `source` included) with invalid settings: `problems` holds one line per setting,
    naming it, the value given and what is allowed; the message is PREFIX and those lines."""

    PREFIX = "Invalid spectrobot camera config: "

    def __init__(self, problems: list[str] | str) -> None:
        self.problems = [problems] if isinstance(problems, str) else list(problems)
        super().__init__(self.PREFIX + "; ".join(self.problems))


class SourceConfigError(ValueError):
    """A setting the device itself rejects (unknown channel, property value outside its selection)."""


class StreamFormatError(RuntimeError):
    """The stream changed under us (e.g. the device's sample rate changed mid-stream)."""
