"""spectrobot-lerobot: high-bandwidth tactile sensors as LeRobot cameras.

Importing this package registers the camera type `spectrobot` with LeRobot (`--robot.cameras=
"{tactile: {type: spectrobot}}"`), and the simulated shake-sort robot, teleoperator and env (sim/).
LeRobot imports it through the `lerobot_camera_spectrobot` shim.
"""

import os as _os

from . import sim  # registers the simulated robot, teleoperator, env and source
from .camera import FrameInfo, SpectrobotCamera
from .config import SpectrobotCameraConfig
from .dsp import SpectrogramSettings, StreamingSpectrogram, render_spectrogram, spectrogram_psd
from .episodes import CONTENT_CLASSES, EpisodeLabel, read_episodes, write_episode
from .sensors import SENSORS, SensorPreset, sensor_preset

__all__ = [
    "CONTENT_CLASSES",
    "SENSORS",
    "EpisodeLabel",
    "FrameInfo",
    "SensorPreset",
    "SpectrobotCamera",
    "SpectrobotCameraConfig",
    "SpectrogramSettings",
    "StreamingSpectrogram",
    "read_episodes",
    "render_spectrogram",
    "sensor_preset",
    "sim",
    "spectrogram_psd",
    "write_episode",
]
__version__ = "0.1.0"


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
