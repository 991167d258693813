"""From sample streams to the frames a camera config describes: the one place that applies every camera
setting to the samples and to the image (unit conversion, decimation, the spectrogram, a device restart,
several sensors in the R, G, B planes, the blank ablation). The live camera, the simulated env, the
re-rendering tools and the tests all use it, so a frame made from the same samples and settings is the same
bytes wherever it is made.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import cv2
import numpy as np

from .config import SpectrobotCameraConfig
from .dsp.decimate import Decimator
from .dsp.streaming import StreamingSpectrogram

log = logging.getLogger(__name__)
VOLTS = "V"


def sample_scaling(config: SpectrobotCameraConfig, source_unit: str) -> tuple[float | None, str]:
    """(divisor, unit of the image) for samples in `source_unit`. The `sensitivity` (V per unit) converts
    only a voltage stream: a source already in a physical unit (the simulated g, an openDAQ channel with
    its own scaling) is shown as it is, so a preset never rescales it twice."""
    if config.sensitivity is not None and source_unit == VOLTS:
        return float(config.sensitivity), config.unit or f"{VOLTS}/{config.sensitivity:g}"
    volt_sensor = config.unit == VOLTS and config.sensitivity == 1.0  # nothing to convert (a piezo's volts)
    if config.sensitivity is not None and config.unit and source_unit != config.unit and not volt_sensor:
        log.warning("spectrobot: the source delivers %r, not volts; sensitivity=%g is not applied and the "
                    "image is in %r", source_unit, config.sensitivity, source_unit)
    return None, source_unit


class ChannelPlane:
    """One channel's samples (source indices and units) in, its grey spectrogram out: one plane of the frame
    (its StreamingSpectrogram's ColumnImager turns the columns into pixels)."""

    def __init__(self, config: SpectrobotCameraConfig, source_unit: str, name: str) -> None:
        self.name = name
        self.settings = config.spectrogram_settings()
        self.scale, self.unit = sample_scaling(config, source_unit)
        self.factor = config.decimate
        self.decimator = Decimator(self.factor) if self.factor > 1 else None
        self.engine = StreamingSpectrogram(self.settings)
        self.discontinuities = 0
        self.first_index: int | None = None  # source index of the first sample of the current stream
        self.newest_index: int | None = None  # source index of the newest sample pushed
        self._lost_before_reset = 0
        self._next: int | None = None  # source index expected next

    @property
    def lost_samples(self) -> int:
        """Source samples missing from the stream so far (drawn black), across device restarts."""
        lost = self.decimator.lost_input if self.decimator is not None else self.engine.lost_samples
        return self._lost_before_reset + lost

    def push(self, data: np.ndarray, first_index: int) -> None:
        if not len(data):
            return
        if self._next is not None and first_index < self._next:  # the device restarted its count
            log.warning("%s: sample index went back to %d; starting a new image", self.name, first_index)
            self._lost_before_reset = self.lost_samples
            self.discontinuities += 1
            self.engine.reset()
            if self.decimator is not None:
                self.decimator = Decimator(self.factor)
            self.first_index = None
        if self.first_index is None:
            self.first_index = first_index
        if self.scale is not None:
            data = data / self.scale
        self._next = first_index + len(data)
        self.newest_index = self._next - 1
        if self.decimator is None:
            self.engine.push(data, first_index)
            return
        out, first_out = self.decimator.push(data, first_index)
        if first_out is not None:
            self.engine.push(out, first_out)


class FrameMaker:
    """Samples of the camera's channels in, camera frames out, exactly as `config` says: one channel is a
    grey image replicated to RGB (as the paper's); two or three are the R, G (and B) planes."""

    def __init__(self, config: SpectrobotCameraConfig, source_units: str | Sequence[str],
                 name: str = "spectrobot") -> None:
        units = [source_units] if isinstance(source_units, str) else list(source_units)
        self.config = config
        self.name = name
        self.settings = config.spectrogram_settings()
        self.channels = [ChannelPlane(config, unit, f"{name} channel {i}") for i, unit in enumerate(units)]
        self.unit = self.channels[0].unit
        self.engine = self.channels[0].engine  # the first (or only) channel's engine
        shape = (self.settings.height, self.settings.width, 3)
        # the blank ablation: everything runs as in training, only the published image is constant
        self._blank = np.full(shape, config.blank_level, dtype=np.uint8) if config.blank else None

    @property
    def lost_samples(self) -> int:
        return sum(c.lost_samples for c in self.channels)

    @property
    def discontinuities(self) -> int:
        return sum(c.discontinuities for c in self.channels)

    @property
    def columns(self) -> int:
        """Image columns made since the first sample (gap columns included), for the channel furthest
        behind: `width` or more means the image shows a full history."""
        return min(c.engine.columns for c in self.channels)

    def push(self, data: np.ndarray, first_index: int, channel: int = 0) -> None:
        self.channels[channel].push(data, first_index)

    def image(self) -> np.ndarray:
        """The current frame, (height, width, 3) uint8 (a new array)."""
        if self._blank is not None:
            return self._blank.copy()
        if len(self.channels) == 1:
            return self.engine.image()
        planes = [c.engine.gray(0) for c in self.channels]
        planes += [np.zeros_like(planes[0])] * (3 - len(planes))
        return cv2.merge(planes)


def render_frame(config: SpectrobotCameraConfig, channels: Sequence[tuple[np.ndarray, int]],
                 source_unit: str = "g") -> np.ndarray:
    """The camera's frame for these samples (one (samples, first source index) per channel, in the source's
    unit), made offline exactly as the live camera makes it."""
    maker = FrameMaker(config, [source_unit] * len(channels))
    for k, (samples, first) in enumerate(channels):
        maker.push(np.asarray(samples, dtype=np.float64), first, k)
    return maker.image()
