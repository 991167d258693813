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
from .errors import DeviceAlreadyConnectedError, DeviceNotConnectedError
from .frames import FrameMaker
from .sources.base import (
    Source,
    Subscription,
    acquire_source,
    check_rate,
    contiguous_runs,
    release_source,
    source_types,
)

log = logging.getLogger(__name__)

FIRST_FRAME_TIMEOUT_S = 1.0  # plus two frame periods: the first frame after the first samples
HISTORY_LOG_S = 0.5  # waiting longer than this for a full image history is worth a log line


@dataclass(frozen=True)
class FrameInfo:
    """What one frame shows: its newest sample, on the device's count and clock, and the losses so far."""

    frame: int  # frames produced since connect(), from 1
    timestamp: float  # time.perf_counter() when the frame was made
    newest_index: int  # stream index of the newest sample in the frame
    device_time: float  # device clock (s) at that sample
    lost_samples: int  # samples missing from the stream since connect() (drawn black)
    discontinuities: int  # times the device restarted its sample count (image started afresh)
    columns: int = 0  # image columns made so far (>= width: the image shows a full history)
    source_stats: dict[str, Any] | None = None  # the backend's link counters, where it keeps them (Teensy)


class SpectrobotCamera(Camera):
    """A tactile sensor seen as a camera whose image is the spectrogram of its last few seconds."""

    def __init__(self, config: SpectrobotCameraConfig) -> None:
        super().__init__(config)
        self.config = config
        self.spectrogram = config.spectrogram_settings()
        self._source_cls = config.source.source_class()
        self.spec = config.source.spec()
        self.channel, self.channel_options = config.source.channel, config.source.channel_options()
        self._source: Source | None = None
        self._sub: Subscription | None = None
        self._connected = False
        self._fps = float(config.fps)
        self._cond = threading.Condition()
        self._frame: np.ndarray | None = None
        self._info: FrameInfo | None = None
        self._consumed = 0
        self._error: BaseException | None = None
        self._maker: FrameMaker | None = None
        self.unit: str | None = config.unit  # the image's physical unit, known once connected

    def __str__(self) -> str:
        return f"SpectrobotCamera({self.spec.kind} {self.spec.address}, channel {self.channel!r})"

    # ---- lifecycle ----------------------------------------------------------------------------
    @property
    def is_connected(self) -> bool:
        return self._connected

    def connect(self, warmup: bool = True) -> None:
        """Open the source (shared per device) and return once the first frame is ready. With `warmup`
        (LeRobot's default) that first frame already shows a full image history, like every later one:
        sources that can supply their recent past do so at once; for the others connect() waits for it
        (about one image span, logged), then `warmup_s` more."""
        if self.is_connected:
            raise DeviceAlreadyConnectedError(f"{self} is already connected")
        history = self.spectrogram.history if warmup else 0
        source = acquire_source(self.spec, self._source_cls)
        sub = None
        try:
            sub = source.subscribe(self.channel, self.channel_options,
                                   max_seconds=max(10.0, 2 * self.spectrogram.seconds), history=history)
            check_rate(sub, self.config.sample_rate, str(self))
        except BaseException:
            if sub is not None:
                source.unsubscribe(sub)
            release_source(source)
            raise
        self._maker = FrameMaker(self.config, sub.unit, str(self))
        self.unit = self._maker.unit
        self._source, self._sub = source, sub
        self._frame, self._info, self._consumed, self._error = None, None, 0, None
        self._frames = 0
        self._connected = True
        frame_clock.join(self._fps, self._tick)
        try:
            self._wait_for_frame(0, FIRST_FRAME_TIMEOUT_S + 2.0 / self._fps)
            if warmup:
                self._wait_for_history()
                if self.config.warmup_s:
                    time.sleep(self.config.warmup_s)
        except BaseException:
            self.disconnect()
            raise

    def _wait_for_history(self) -> None:
        """Block until the newest frame shows `width` columns made since connect()."""
        s = self.spectrogram
        with self._cond:
            info = self._info
        if info is None or info.columns >= s.width:
            return
        missing_s = (s.width - info.columns) * s.hop / s.sample_rate
        bound = missing_s * 1.5 + FIRST_FRAME_TIMEOUT_S + 2.0 / self._fps
        if missing_s > HISTORY_LOG_S:
            log.info("%s: waiting %.1f s for a full %.2f s image history (n_fft %d at %g S/s), so that the first "
                     "frame shows as much as every later one; connect(warmup=False) skips this",
                     self, missing_s, s.seconds, s.n_fft, s.sample_rate)
        deadline = time.perf_counter() + bound
        with self._cond:
            while self._info is None or self._info.columns < s.width:
                if self._error is not None:
                    raise self._error
                remaining = deadline - time.perf_counter()
                if remaining <= 0 or not self._connected:
                    have = self._info.columns if self._info else 0
                    raise TimeoutError(f"{self}: the image history did not fill within {bound:.1f} s "
                                       f"({have} of {s.width} columns); is the device delivering "
                                       f"{s.sample_rate:g} S/s?")
                self._cond.wait(remaining)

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
            for first_index, _, data in contiguous_runs([(b.first_index, None, b.data) for b in blocks]):
                self._push(data, first_index)
            self._frames += 1
            self._publish(self._frames, blocks[-1])

    def _push(self, data: np.ndarray, first_index: int) -> None:
        assert self._maker is not None
        self._maker.push(data, first_index)

    def _publish(self, number: int, newest: Any) -> None:
        maker = self._maker
        assert maker is not None
        last = newest.end_index - 1
        info = FrameInfo(
            frame=number,
            timestamp=time.perf_counter(),
            newest_index=last,
            device_time=newest.device_time + (len(newest.data) - 1) / newest.sample_rate,
            lost_samples=maker.lost_samples,
            discontinuities=maker.discontinuities,
            columns=maker.columns,
            source_stats=dict(stats) if (stats := getattr(self._source, "stats", None)) else None,
        )
        image = maker.image()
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
        return self._wait_for_frame(current, max(1.0, 10.0 / self._fps))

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
        for kind, config_cls in source_types().items():
            try:
                found += config_cls.source_class().find()
            except ImportError as exc:
                log.info("spectrobot source %r unavailable: %s", kind, exc)
            except Exception as exc:
                log.warning("spectrobot source %r: discovery failed: %s", kind, exc)
        return found
