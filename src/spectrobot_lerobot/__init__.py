"""spectrobot-lerobot: high-bandwidth tactile sensors as LeRobot cameras.

Importing this package registers the camera type `spectrobot` with LeRobot (`--robot.cameras=
"{tactile: {type: spectrobot}}"`), and the simulated shake-sort robot, teleoperator and env (sim/).
LeRobot imports it through the `lerobot_camera_spectrobot` shim.
"""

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
