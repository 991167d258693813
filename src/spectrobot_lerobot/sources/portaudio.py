"""PortAudio (the `sounddevice` package), lazily: the helpers that the sound-card source and the listener
(listen.py) share to find a device, ask what it accepts, and count the streams this process holds open.

`sounddevice` is imported only when a stream is about to open (or `spectrobot-find` asks), so configs
decode and validate without it.
"""

from __future__ import annotations

import threading
from collections.abc import Mapping
from types import ModuleType
from typing import Any

from ..errors import SourceConnectionError
from .base import import_sdk

STANDARD_RATES = (44_100, 48_000, 88_200, 96_000, 176_400, 192_000, 352_800, 384_000)
INSTALL_HINT = ("pip install 'lerobot_camera_spectrobot[soundcard]' (the sounddevice package) and the PortAudio "
                "library (Debian/Ubuntu: apt-get install libportaudio2)")


def portaudio() -> ModuleType:
    """The `sounddevice` module; SourceSdkMissingError with the install hint when it or PortAudio is missing
    (an OSError: sounddevice is there but libportaudio is not)."""
    return import_sdk("sounddevice", "soundcard", "sounddevice and PortAudio", INSTALL_HINT)


_streams_lock = threading.Lock()
_streams_open = 0  # PortAudio streams of this process opened through `stream_opened()`


def stream_opened() -> None:
    global _streams_open
    with _streams_lock:
        _streams_open += 1


def stream_closed() -> None:
    global _streams_open
    with _streams_lock:
        _streams_open = max(0, _streams_open - 1)


def close_stream(stream: Any) -> None:
    """Close a stream counted by `stream_opened()` (which also stops it), whatever PortAudio says."""
    try:
        stream.close(ignore_errors=True)
    finally:
        stream_closed()


def refresh_devices(sd: ModuleType) -> bool:
    """Re-enumerate PortAudio's devices (PortAudio lists them once, at initialisation: an interface
    plugged in later, or back in after a pull, is invisible until then). Only while none of our
    streams is open, since re-initialising PortAudio closes every stream. True if it re-enumerated."""
    with _streams_lock:
        if _streams_open:
            return False
        sd._terminate()  # sounddevice's documented way to refresh the device list
        sd._initialize()
        return True


def device_line(dev: Mapping[str, Any], kind: str = "input") -> str:
    n = dev[f"max_{kind}_channels"]
    return f"{dev['index']}: {dev['name']!r} ({n} {kind} channel{'s' if n != 1 else ''}, " \
           f"default {dev['default_samplerate']:g} Hz)"


def resolve_device(sd: ModuleType, device: int | str, kind: str = "input") -> dict[str, Any]:
    """The PortAudio device `device` names: an index, 'default', an exact name, or a unique part of a
    name (any case). SourceConnectionError listing the devices of that kind otherwise."""
    devices = [dict(d) for d in sd.query_devices()]
    usable = [d for d in devices if d[f"max_{kind}_channels"] > 0]
    listing = "; ".join(device_line(d, kind) for d in usable) or "none"
    text = str(device).strip()
    if text.isdigit():
        index = int(text)
        match = [d for d in usable if d["index"] == index]
    elif text.casefold() == "default":
        index = sd.default.device[0 if kind == "input" else 1]
        match = [d for d in usable if d["index"] == index]
        if not match:
            match = [d for d in usable if d["name"] == "default"]
    else:
        match = [d for d in usable if d["name"] == text] or [
            d for d in usable if text.casefold() in d["name"].casefold()]
    if len(match) == 1:
        return match[0]
    what = "matches several" if match else "matches no"
    raise SourceConnectionError(
        f"soundcard device={device!r} {what} {kind} device{'s' if match else ''}"
        f"{': ' + '; '.join(device_line(d, kind) for d in match) if match else ''}; {kind} devices: {listing}. "
        "Give the index or a unique part of the name (`spectrobot-find` lists them); an interface plugged in "
        "just now appears once no soundcard stream is open")


def supported_rates(sd: ModuleType, index: int, channels: int = 1, kind: str = "input") -> list[int]:
    """The standard rates the device accepts (PortAudio opens it briefly for each)."""
    check = sd.check_input_settings if kind == "input" else sd.check_output_settings
    rates = []
    for rate in STANDARD_RATES:
        try:
            check(device=index, channels=channels, dtype="float32", samplerate=rate)
        except (sd.PortAudioError, ValueError):  # refused rate, busy device, settings sounddevice rejects
            continue
        rates.append(rate)
    return rates
