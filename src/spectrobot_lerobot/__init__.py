"""spectrobot-lerobot: high-bandwidth tactile sensors as LeRobot cameras.

LeRobot imports this package through the `lerobot_camera_spectrobot` shim, which registers the camera type
`spectrobot` with LeRobot (`--robot.cameras="{tactile: {type: spectrobot}}"`) and the simulated shake-sort
robot, teleoperator and env (sim/). The public names below load on first use (and with them that
registration), so that `spectrobot_lerobot.dsp`, the pure numerics, imports without LeRobot.
"""

import importlib as _importlib
import os as _os
from typing import Any as _Any

from .version import __version__ as __version__

# public name -> the module that defines it; the first one used loads them all, as a plain import did
_PUBLIC = {
    "CONTENT_CLASSES": "episodes", "EpisodeLabel": "episodes", "read_episodes": "episodes",
    "write_episode": "episodes", "FrameInfo": "camera", "SpectrobotCamera": "camera",
    "SpectrobotCameraConfig": "config", "SpectrogramSettings": "dsp", "StreamingSpectrogram": "dsp",
    "render_spectrogram": "dsp", "spectrogram_psd": "dsp", "SENSORS": "sensors", "SensorPreset": "sensors",
    "sensor_preset": "sensors", "sim": "sim",
}
__all__ = sorted(_PUBLIC)


def __getattr__(name: str) -> _Any:
    if name not in _PUBLIC:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    for module in dict.fromkeys(_PUBLIC.values()):  # registers the camera, the sim robot/teleop and sources
        _importlib.import_module(f".{module}", __name__)
    for public, module in _PUBLIC.items():
        globals()[public] = _importlib.import_module(f".{module}", __name__) if public == module else \
            getattr(_importlib.import_module(f".{module}", __name__), public)
    return globals()[name]


def __dir__() -> list[str]:
    return sorted([*globals(), *_PUBLIC])


def _quiet_ffmpeg() -> None:
    """LeRobot's video encoder hands FFmpeg's log back to FFmpeg's own stderr printer after every episode,
    which then prints the x264 statistics and, for the full-range pixel format that keeps tactile frames
    lossless, a deprecation note per frame. Keep FFmpeg to its errors (SPECTROBOT_FFMPEG_LOG=warning|info
    to see more)."""
    try:
        import av
    except ImportError:
        return
    level = _os.environ.get("SPECTROBOT_FFMPEG_LOG", "error").upper()
    av.logging.set_libav_level(getattr(av.logging, level, av.logging.ERROR))


_quiet_ffmpeg()
