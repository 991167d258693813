"""spectrobot-lerobot: high-bandwidth tactile sensors as LeRobot cameras.

Importing this package registers the camera type `spectrobot` with LeRobot (`--robot.cameras=
"{tactile: {type: spectrobot}}"`), and the simulated shake-sort robot, teleoperator and env (sim/).
LeRobot imports it through the `lerobot_camera_spectrobot` shim.
"""

from . import sim  # registers the simulated robot, teleoperator, env and source
from .camera import FrameInfo, SpectrobotCamera
from .config import SpectrobotCameraConfig
from .dsp import SpectrogramSettings, StreamingSpectrogram, render_spectrogram, spectrogram_psd

__all__ = [
    "FrameInfo",
    "SpectrobotCamera",
    "SpectrobotCameraConfig",
    "SpectrogramSettings",
    "StreamingSpectrogram",
    "render_spectrogram",
    "sim",
    "spectrogram_psd",
]
__version__ = "0.1.0"
