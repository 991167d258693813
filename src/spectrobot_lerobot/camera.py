"""SpectrobotCamera: joins one source subscription to one streaming spectrogram, as a LeRobot camera.

Every 1/fps the frame clock (one thread for all cameras of one frame rate) ticks the camera: the
samples that arrived since the last tick go to the engine, and a new frame is published when there
were any. A source that stops delivering therefore stops the frames, and `read_latest()` notices it:
it raises the source's own error (naming the device) as soon as the source reports one, and a
TimeoutError once the newest frame is older than `max_age_ms`.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from lerobot.cameras.camera import Camera

from . import frame_clock
from .config import SpectrobotCameraConfig
from .dsp.streaming import StreamingSpectrogram
from .errors import DeviceAlreadyConnectedError, DeviceNotConnectedError, SourceConfigError
from .sources.base import (
    SOURCE_TYPES,
    SampleBlock,
    Source,
    Subscription,
    acquire_source,
    release_source,
    source_class,
)

log = logging.getLogger(__name__)

RATE_TOLERANCE = 1e-3  # 0.1 %: beyond it the image's frequency axis would be visibly wrong
FIRST_FRAME_TIMEOUT_S = 1.0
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


def contiguous_runs(blocks: list[SampleBlock]) -> list[tuple[int, np.ndarray]]:
    """Blocks joined into (first_index, samples) runs without gaps: one engine call per run, since each
    call has a fixed cost (a tick often brings several small blocks at 200 kS/s)."""
    runs: list[tuple[int, list[np.ndarray]]] = []
    end = None
    for block in blocks:
        if runs and block.first_index == end:
            runs[-1][1].append(block.data)
        else:
            runs.append((block.first_index, [block.data]))
        end = block.end_index
    return [(first, parts[0] if len(parts) == 1 else np.concatenate(parts)) for first, parts in runs]


@dataclass(frozen=True)
class FrameInfo:
    """What one frame shows: its newest sample, on the device's count and clock, and the losses so far."""

    frame: int  # frames produced since connect(), from 1
    timestamp: float  # time.perf_counter() when the frame was made
    newest_index: int  # stream index of the newest sample in the frame
    device_time: float  # device clock (s) at that sample
    lost_samples: int  # samples missing from the stream since connect() (drawn black)
    discontinuities: int  # times the device restarted its sample count (image started afresh)
    source_stats: dict[str, Any] | None = None  # the backend's link counters, where it keeps them (Teensy)


class SpectrobotCamera(Camera):
    """A tactile sensor seen as a camera whose image is the spectrogram of its last few seconds."""

    def __init__(self, config: SpectrobotCameraConfig) -> None:
        super().__init__(config)
        self.config = config
        self.settings = config.spectrogram_settings()
        self._source_cls = source_class(config.source)
        self.spec, self.channel, self.channel_options = self._source_cls.spec_for(config.settings())
        self._source: Source | None = None
        self._sub: Subscription | None = None
        self._connected = False
        self._fps = float(config.fps or 30)
        self._cond = threading.Condition()
        self._frame: np.ndarray | None = None
        self._info: FrameInfo | None = None
        self._consumed = 0
        self._error: BaseException | None = None
        self._scale: float | None = None  # samples are divided by it (volts -> the sensor's unit)
        self.unit: str | None = config.unit  # the image's physical unit, known once connected
        # the blank ablation: everything runs as in training, only the published image is constant
        shape = (self.settings.height, self.settings.width, 3)
        self._blank = np.full(shape, config.blank_level, dtype=np.uint8) if config.blank else None

    def __str__(self) -> str:
        return f"SpectrobotCamera({self.spec.kind} {self.spec.address}, channel {self.channel!r})"

    # ---- lifecycle ----------------------------------------------------------------------------
    @property
    def is_connected(self) -> bool:
        return self._connected

    def connect(self, warmup: bool = True) -> None:
        if self.is_connected:
            raise DeviceAlreadyConnectedError(f"{self} is already connected")
        source = acquire_source(self.spec, self._source_cls)
        try:
            sub = source.subscribe(self.channel, self.channel_options, max_seconds=max(10.0, 2 * self.settings.seconds))
            self._check_rate(sub)
        except BaseException:
            release_source(source)
            raise
        self._scale, self.unit = sample_scaling(self.config, sub.unit)
        self._source, self._sub = source, sub
        self._engine = StreamingSpectrogram(self.settings)
        self._lost_before_reset = 0
        self._discontinuities = 0
        self._frame, self._info, self._consumed, self._error = None, None, 0, None
        self._frames = 0
        self._connected = True
        frame_clock.join(self._fps, self._tick)
        try:
            self._wait_for_frame(0, FIRST_FRAME_TIMEOUT_S + (self.config.warmup_s if warmup else 0.0))
        except BaseException:
            self.disconnect()
            raise
        if warmup and self.config.warmup_s:
            time.sleep(self.config.warmup_s)

    def _check_rate(self, sub: Subscription) -> None:
        want, got = self.config.sample_rate, sub.sample_rate
        if abs(got - want) > RATE_TOLERANCE * want:
            raise SourceConfigError(
                f"{self}: the device delivers {got:g} S/s on {sub.channel.name!r} but sample_rate={want:g} "
                f"was configured (tolerance {RATE_TOLERANCE:.1%}); set sample_rate: {got:g}")

    def disconnect(self) -> None:
        if not self.is_connected:
            raise DeviceNotConnectedError(f"{self} is not connected")
        frame_clock.leave(self._fps, self._tick)
        self._connected = False
        with self._cond:
            self._cond.notify_all()
        if self._source is not None and self._sub is not None:
            self._source.unsubscribe(self._sub)
            release_source(self._source)
        self._source, self._sub = None, None

    # ---- the worker ---------------------------------------------------------------------------
    def _tick(self) -> None:
        """One frame period: feed what arrived to the engine and publish a frame if anything did."""
        assert self._sub is not None
        try:
            blocks = self._sub.read(timeout=0.0)
        except Exception as exc:  # the source's fault: keep it for the readers, retry next tick
            with self._cond:
                self._error = exc
                self._cond.notify_all()
            return
        if blocks:
            for first_index, data in contiguous_runs(blocks):
                self._push(data, first_index)
            self._frames += 1
            self._publish(self._frames, blocks[-1])

    def _push(self, data: np.ndarray, first_index: int) -> None:
        if self._scale is not None:
            data = data / self._scale
        try:
            self._engine.push(data, first_index)
        except ValueError:  # the device restarted its count: a new stream, a fresh image
            log.warning("%s: sample index went back to %d; starting a new image", self, first_index)
            self._lost_before_reset += self._engine.lost_samples
            self._discontinuities += 1
            self._engine.reset()
            self._engine.push(data, first_index)

    def _publish(self, number: int, newest: Any) -> None:
        s = self._engine
        last = newest.end_index - 1
        info = FrameInfo(
            frame=number,
            timestamp=time.perf_counter(),
            newest_index=last,
            device_time=newest.device_time + (len(newest.data) - 1) / newest.sample_rate,
            lost_samples=self._lost_before_reset + s.lost_samples,
            discontinuities=self._discontinuities,
            source_stats=dict(stats) if (stats := getattr(self._source, "stats", None)) else None,
        )
        image = s.image() if self._blank is None else self._blank.copy()
        with self._cond:
            self._frame, self._info, self._error = image, info, None
            self._cond.notify_all()

    # ---- reading ------------------------------------------------------------------------------
    def _require_connected(self) -> None:
        if not self.is_connected:
            raise DeviceNotConnectedError(f"{self} is not connected. Call connect() first.")

    def _wait_for_frame(self, after: int, timeout_s: float) -> np.ndarray:
        """The newest frame numbered above `after`, waiting up to `timeout_s`."""
        deadline = time.perf_counter() + timeout_s
        with self._cond:
            while self._info is None or self._info.frame <= after:
                if self._error is not None:
                    raise self._error
                remaining = deadline - time.perf_counter()
                if remaining <= 0 or not self._connected:
                    raise TimeoutError(f"{self}: no new frame within {timeout_s * 1e3:.0f} ms "
                                       f"(is the device streaming?)")
                self._cond.wait(remaining)
            assert self._frame is not None
            self._consumed = self._info.frame
            return self._frame

    def read(self) -> np.ndarray:
        """The next frame made after this call (blocks up to 10 frame periods, at least 1 s)."""
        self._require_connected()
        with self._cond:
            current = self._info.frame if self._info else 0
        return self._wait_for_frame(current, max(1.0, 10.0 / float(self.config.fps or 30)))

    def async_read(self, timeout_ms: float = 200) -> np.ndarray:
        """The newest frame not yet returned by read/async_read, waiting up to `timeout_ms` for one."""
        self._require_connected()
        return self._wait_for_frame(self._consumed, timeout_ms / 1e3)

    def read_latest(self, max_age_ms: int = 500) -> np.ndarray:
        """The newest frame, without waiting. Raises the source's error if it reported one, or
        TimeoutError if the newest frame is older than `max_age_ms` (a silent device)."""
        self._require_connected()
        with self._cond:
            frame, info, error = self._frame, self._info, self._error
        if error is not None:
            raise error
        if frame is None or info is None:
            raise RuntimeError(f"{self} has not produced a frame yet")
        age_ms = (time.perf_counter() - info.timestamp) * 1e3
        if age_ms > max_age_ms:
            raise TimeoutError(f"{self}: newest frame is {age_ms:.0f} ms old (max_age_ms={max_age_ms}); "
                               f"the device has stopped delivering samples")
        return frame

    @property
    def frame_info(self) -> FrameInfo | None:
        """Newest sample index, device time and lost-sample count of the newest frame."""
        with self._cond:
            return self._info

    @property
    def lost_samples(self) -> int:
        info = self.frame_info
        return info.lost_samples if info else 0

    # ---- discovery ----------------------------------------------------------------------------
    @staticmethod
    def find_cameras() -> list[dict[str, Any]]:
        """Every source each backend can reach now; a backend whose SDK is missing is skipped."""
        found: list[dict[str, Any]] = []
        for kind in SOURCE_TYPES:
            try:
                found += source_class(kind).find()
            except ImportError as exc:
                log.info("spectrobot source %r unavailable: %s", kind, exc)
            except Exception as exc:
                log.warning("spectrobot source %r: discovery failed: %s", kind, exc)
        return found
