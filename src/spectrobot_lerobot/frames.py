"""From a sample stream to the frames a camera config describes: the one place that applies every
camera setting to the samples and to the image (unit conversion, the spectrogram, a device restart, the
blank ablation). The live camera and the simulated env both use it, so an env frame and a camera frame
of the same samples and settings are the same bytes.
"""

from __future__ import annotations

import logging

import numpy as np

from .config import SpectrobotCameraConfig
from .dsp.streaming import StreamingSpectrogram

log = logging.getLogger(__name__)
VOLTS = "V"


def sample_scaling(config: SpectrobotCameraConfig, source_unit: str) -> tuple[float | None, str]:
    """(divisor, unit of the image) for samples in `source_unit`. The `sensitivity` (V per unit) converts
    only a voltage stream: a source already in a physical unit (the simulated g, an openDAQ channel with
    its own scaling) is shown as it is, so a preset never rescales it twice."""
    if config.sensitivity is not None and source_unit == VOLTS:
        return float(config.sensitivity), config.unit or f"{VOLTS}/{config.sensitivity:g}"
    if config.sensitivity is not None and config.unit and source_unit != config.unit:
        log.warning("spectrobot: the source delivers %r, not volts; sensitivity=%g is not applied and the "
                    "image is in %r", source_unit, config.sensitivity, source_unit)
    return None, source_unit


class FrameMaker:
    """Samples of one channel in, camera frames out, exactly as `config` says."""

    def __init__(self, config: SpectrobotCameraConfig, source_unit: str, name: str = "spectrobot") -> None:
        self.config = config
        self.name = name
        self.settings = config.spectrogram_settings()
        self.scale, self.unit = sample_scaling(config, source_unit)
        self.engine = StreamingSpectrogram(self.settings)
        self.discontinuities = 0
        self._lost_before_reset = 0
        shape = (self.settings.height, self.settings.width, 3)
        # the blank ablation: everything runs as in training, only the published image is constant
        self._blank = np.full(shape, config.blank_level, dtype=np.uint8) if config.blank else None

    @property
    def lost_samples(self) -> int:
        """Samples missing from the stream so far (drawn black), across device restarts."""
        return self._lost_before_reset + self.engine.lost_samples

    @property
    def columns(self) -> int:
        """Image columns made since the first sample (gap columns included): `width` or more means the
        image shows a full history."""
        return self.engine.columns

    def push(self, data: np.ndarray, first_index: int) -> None:
        if self.scale is not None:
            data = data / self.scale
        if self.engine.next_index is not None and first_index < self.engine.next_index:
            # the device restarted its count: a new stream, a fresh image
            log.warning("%s: sample index went back to %d; starting a new image", self.name, first_index)
            self._lost_before_reset += self.engine.lost_samples
            self.discontinuities += 1
            self.engine.reset()
        self.engine.push(data, first_index)

    def image(self) -> np.ndarray:
        """The current frame, (height, width, 3) uint8 (a new array)."""
        return self.engine.image() if self._blank is None else self._blank.copy()
