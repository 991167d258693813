"""The package's exceptions, built on LeRobot's own so that stock robot code handles them as usual."""

from __future__ import annotations

from lerobot.utils.errors import DeviceAlreadyConnectedError, DeviceNotConnectedError

__all__ = [
    "DeviceAlreadyConnectedError",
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


class SourceConfigError(ValueError):
    """A setting the device itself rejects (unknown channel, property value outside its selection)."""


class StreamFormatError(RuntimeError):
    """The stream changed under us (e.g. the device's sample rate changed mid-stream)."""
