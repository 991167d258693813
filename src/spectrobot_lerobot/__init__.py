"""spectrobot-lerobot: high-bandwidth tactile sensors as LeRobot cameras.

Importing this package registers the camera type `spectrobot` with LeRobot (`--robot.cameras=
"{tactile: {type: spectrobot}}"`). LeRobot imports it through the `lerobot_camera_spectrobot` shim.
"""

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
    "spectrogram_psd",
]
__version__ = "0.1.0"
