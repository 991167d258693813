"""The openDAQ SDK, lazily, and the process-wide Instance with its pool of device connections.

All openDAQ sources of a process share one Instance: it lives as long as the process once made, since with
SDK 3.40.3 each Instance leaves 4 native worker threads behind when it is dropped. Device connections are
kept too: the last camera leaving a device leaves it in the Instance, idle (no readers, so nothing
streams), and the next connect to the same connection string reuses it while it is still connected.
SDK 3.40.3 leaks three fds (an asio io_context: epoll, eventfd, timerfd) on every `remove_device` of a
native-configuration (daq.nd://) device, so removing and re-adding would exhaust a 1024-fd process after
~340 connect/disconnect cycles; `close_idle_devices()` removes the kept ones (and runs at exit).
"""

from __future__ import annotations

import atexit
import logging
import os
import threading
from dataclasses import dataclass
from typing import Any

from .base import import_sdk

log = logging.getLogger(__name__)

INSTALL_HINT = "pip install 'lerobot_camera_spectrobot[opendaq]'"
#: The SDK's own log level (Trace, Debug, Info, Warn, Error, Critical, Off); default Critical.
LOG_LEVEL_ENV = "SPECTROBOT_OPENDAQ_LOG_LEVEL"


def sdk() -> Any:
    """The `opendaq` module; SourceSdkMissingError with the install hint when it is not installed."""
    return import_sdk("opendaq", "opendaq", "the openDAQ SDK", INSTALL_HINT)


@dataclass
class _HeldDevice:
    device: Any
    users: int = 0


_instance_lock = threading.Lock()
_instance: Any = None
_devices: dict[str, _HeldDevice] = {}  # connection string -> device, in use or idle
_connection_locks: dict[str, threading.Lock] = {}  # one add_device at a time per connection string
_removals = 0  # devices removed from the Instance so far


def shared_instance() -> Any:
    """The process's openDAQ Instance, made on first use."""
    global _instance
    with _instance_lock:
        if _instance is None:
            opendaq = sdk()
            builder = opendaq.InstanceBuilder()
            # the SDK logs every reconnection attempt to stdout; faults reach the user as exceptions instead
            level = os.environ.get(LOG_LEVEL_ENV, "Critical")
            builder.global_log_level = getattr(opendaq.LogLevel, level, opendaq.LogLevel.Critical)
            _instance = builder.build()
        return _instance


def device_connected(device: Any) -> bool:
    """Whether every link of the device (configuration, streaming) reports Connected."""
    try:
        statuses = device.connection_status_container.statuses
        return all(str(v.name) == "Connected" for v in statuses.values())
    except RuntimeError:
        return False


def open_device(connection: str) -> Any:
    """The device for `connection`: the one already added (in use, or idle and still connected) or a
    new one. Raises RuntimeError from the SDK when it cannot be opened. Pair with `close_device`."""
    instance = shared_instance()
    with _instance_lock:
        lock = _connection_locks.setdefault(connection, threading.Lock())
    with lock:  # one add_device per connection string at a time
        with _instance_lock:
            held = _devices.get(connection)
        if held is not None:
            up = device_connected(held.device)
            with _instance_lock:
                if _devices.get(connection) is held and (held.users or up):
                    held.users += 1
                    return held.device
            _remove_device(connection, held)  # idle and down: a fresh connection is the quicker way back
        held = _HeldDevice(_add_device(instance, connection), users=1)
        with _instance_lock:
            _devices[connection] = held
        return held.device


def _add_device(instance: Any, connection: str) -> Any:
    try:
        return instance.add_device(connection)
    except RuntimeError as exc:
        # An Instance holds one device per local id; an idle one kept from another connection string may
        # have this one's (a device that moved to another address; test servers all share theirs)
        if "same local ID already exists" not in str(exc) or not close_idle_devices():
            raise
    return instance.add_device(connection)


def close_device(connection: str) -> None:
    """One user less; the device stays added, idle, for the next `open_device`."""
    with _instance_lock:
        held = _devices.get(connection)
        if held is not None:
            held.users = max(0, held.users - 1)


def close_idle_devices(connection: str | None = None) -> int:
    """Remove the idle devices (or the one of `connection`) from the Instance, at the cost of SDK 3.40.3's
    three leaked fds each; returns how many were removed. Runs at exit, before the SDK is torn down."""
    with _instance_lock:
        idle = [(c, h) for c, h in _devices.items() if h.users == 0 and connection in (None, c)]
    return sum(_remove_device(c, h) for c, h in idle)


atexit.register(close_idle_devices)


def kept_devices() -> dict[str, int]:
    """Added devices and their users (0: idle, kept for reuse), for tests and diagnostics."""
    with _instance_lock:
        return {c: h.users for c, h in _devices.items()}


def removed_devices() -> int:
    """Devices this process has removed from the Instance (SDK 3.40.3 leaks three fds for each)."""
    with _instance_lock:
        return _removals


def _remove_device(connection: str, held: _HeldDevice) -> bool:
    """Remove `held` if it is still the idle device of `connection` (a user may have taken it meanwhile)."""
    global _removals
    with _instance_lock:
        if _devices.get(connection) is not held or held.users:
            return False
        del _devices[connection]
        _removals += 1
    try:
        shared_instance().remove_device(held.device)
    except RuntimeError as exc:
        log.debug("removing %s: %s", connection, exc)
    return True
