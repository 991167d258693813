"""SpectrobotCameraConfig: one flat, validated description of a tactile camera.

`{type: spectrobot}` alone is complete: the simulated sensor at the paper's reference condition
(20 kS/s, n_FFT 512, 0-10 kHz, 224 x 224 at 30 fps). Every setting is checked here, once, and a bad one
raises a ValueError naming the field, the value and what is allowed.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from lerobot.cameras.configs import CameraConfig

from .dsp.spectrogram import SpectrogramSettings, settings_problems
from .sources.base import SOURCE_TYPES, source_class

SPECTROGRAM_FIELDS = ("n_fft", "f_min", "f_max", "db_min", "db_max", "window", "tukey_alpha", "width", "height")


@CameraConfig.register_subclass("spectrobot")
@dataclass(kw_only=True)
class SpectrobotCameraConfig(CameraConfig):
    # where the samples come from
    source: str = "simulated"
    channel: int | str = 0  # index, or the device's channel/signal name
    sample_rate: float = 20_000.0  # S/s; checked against what the device really delivers
    # the spectrogram (see README: "The spectrogram")
    n_fft: int = 512
    f_min: float = 0.0
    f_max: float | None = None  # None: Nyquist, sample_rate / 2
    db_min: float = -110.0  # dB re 1 unit^2/Hz -> pixel 0
    db_max: float = -40.0  # -> pixel 255
    window: str = "tukey"
    tukey_alpha: float = 0.25
    # the image (CameraConfig's own fields, with the paper's defaults)
    fps: int | None = 30
    width: int | None = 224
    height: int | None = 224
    # simulated source
    seed: int = 0
    paced: bool = True  # False: as fast as the consumer takes samples (tests, benchmarks)
    # openDAQ source
    connection: str = ""  # openDAQ connection string, e.g. daq.nd://192.168.1.20
    channel_properties: dict[str, Any] = field(default_factory=dict)
    device_properties: dict[str, Any] = field(default_factory=dict)
    # Teensy 4.1 + ADS8688 source
    port: str = ""  # serial port, e.g. /dev/ttyACM0
    range: float = 10.24  # ADS8688 input range in V (see README: Teensy)
    unipolar: bool = False
    # the camera
    warmup_s: float = 0.0  # extra time connect() waits after the first frame

    def __post_init__(self) -> None:
        problems: list[str] = []
        if self.source not in SOURCE_TYPES:
            problems.append(f"source={self.source!r} is invalid: allowed {sorted(SOURCE_TYPES)}")
        if not isinstance(self.fps, int) or isinstance(self.fps, bool) or self.fps <= 0:
            problems.append(f"fps={self.fps!r} is invalid: it must be a positive whole number of frames per second")
        if not isinstance(self.channel, int | str) or isinstance(self.channel, bool):
            problems.append(f"channel={self.channel!r} is invalid: give an index or a channel name")
        if self.warmup_s < 0:
            problems.append(f"warmup_s={self.warmup_s!r} is invalid: it must be >= 0 seconds")
        problems += settings_problems(self.spectrogram_values())
        if not problems:
            problems += source_class(self.source).settings_problems(self.settings())
        if problems:
            raise ValueError("Invalid spectrobot camera config: " + "; ".join(problems))

    def spectrogram_values(self) -> dict[str, Any]:
        values = {name: getattr(self, name) for name in SPECTROGRAM_FIELDS}
        values["sample_rate"] = self.sample_rate
        return values

    def spectrogram_settings(self) -> SpectrogramSettings:
        return SpectrogramSettings(**self.spectrogram_values())

    def settings(self) -> dict[str, Any]:
        """All fields as a plain mapping, as the source backends read them."""
        values = asdict(self)
        values["type"] = self.type
        return values
