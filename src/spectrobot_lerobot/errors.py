"""The package's exceptions, built on LeRobot's own so that stock robot code handles them as usual."""

from __future__ import annotations

from lerobot.utils.errors import DeviceAlreadyConnectedError, DeviceNotConnectedError

__all__ = [
    "DeviceAlreadyConnectedError",
    "DeviceNotConnectedError",
    "SourceConfigError",
    "SourceConnectionError",
    "SourceLostError",
    "StreamFormatError",
]


class SourceConnectionError(DeviceNotConnectedError):
    """A device could not be opened: wrong address, nothing answering, refused settings."""


class SourceLostError(DeviceNotConnectedError):
    """A device that was streaming stopped answering (server killed, cable pulled, port closed)."""


class SourceConfigError(ValueError):
    """A setting the device itself rejects (unknown channel, property value outside its selection)."""


class StreamFormatError(RuntimeError):
    """The stream changed under us (e.g. the device's sample rate changed mid-stream)."""
