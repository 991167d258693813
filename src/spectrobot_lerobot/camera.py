"""SpectrobotCamera: joins source subscriptions (one per channel shown) to the frame maker, as a LeRobot camera.

Every 1/fps the frame clock (one thread for all cameras of one frame rate) ticks the camera: the
samples that arrived since the last tick go to the frame maker, and a new frame is published when there
were any. A source that stops delivering therefore stops the frames, and `read_latest()` notices it:
it raises the source's own error (naming the device) as soon as the source reports one, and a
TimeoutError once the newest frame is older than `max_age_ms`. With `raw_dir` the camera also keeps every
sample it received, every frame it made and every frame it handed out (sidecar.py).
"""

from __future__ import annotations

import logging
import os
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from lerobot.cameras.camera import Camera
from lerobot.utils.decorators import check_if_already_connected, check_if_not_connected

from . import frame_clock
from .config import SpectrobotCameraConfig
from .errors import DeviceNotConnectedError, SourceSdkMissingError
from .frames import FrameMaker
from .listen import Listener
from .sidecar import RawChannel, RawRecorder
from .sources.base import (
    Source,
    Subscription,
    acquire_source,
    check_rate,
    contiguous_runs,
    fresh_error,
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
    newest_index: int  # stream index of the newest sample in the frame (of the first channel)
    device_time: float  # device clock (s) at that sample
    lost_samples: int  # samples missing from the stream since connect() (drawn black)
    discontinuities: int  # times the device restarted its sample count (image started afresh)
    columns: int = 0  # image columns made so far (>= width: the image shows a full history)
    source_stats: dict[str, Any] | None = None  # the backend's link counters, where it keeps them (Teensy)
    newest_indices: tuple[int, ...] = ()  # per channel shown, the stream index of its newest sample


def stale_cause(since_tick_ms: float, fps: float, since_poll_ms: float, poll_interval_s: float) -> str:
    """Why no frame is new: the frame clock itself did not run (this process starved of CPU), the source's
    reader did not finish a read for many poll intervals (starved, or blocked: the samples may be waiting
    in the device's buffers), or both ran and no samples had arrived (the device stopped)."""
    load = f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"
    if since_tick_ms > 3 * 1e3 / fps:
        return (f"the camera's frame clock has not run for {since_tick_ms:.0f} ms: this process is starved of "
                f"CPU ({load}), not the device; free the CPU or raise the priority of the recording")
    if since_poll_ms > max(250.0, 5e3 * poll_interval_s):
        return (f"the source's reader thread has not finished a read for {since_poll_ms:.0f} ms: it is starved of "
                f"CPU or blocked ({load}), so the device's samples have not been taken yet; free the CPU or "
                f"raise the priority of the recording")
    return f"the frame clock runs but no samples arrived: the device has stopped delivering samples ({load})"


class SpectrobotCamera(Camera):
    """A tactile sensor seen as a camera whose image is the spectrogram of its last few seconds.

    Example:
        ```python
        from spectrobot_lerobot import SpectrobotCamera, SpectrobotCameraConfig
        from spectrobot_lerobot.sources import TeensySourceConfig

        config = SpectrobotCameraConfig(sensor="iepe_dragonfly", source=TeensySourceConfig(port="/dev/ttyACM2"))
        camera = SpectrobotCamera(config)
        camera.connect()  # returns once the first frame shows a full image history

        image = camera.read()  # (224, 224, 3) uint8: the next frame made after this call
        image = camera.async_read()  # the newest frame not yet returned, waiting up to 200 ms for one
        image = camera.read_latest()  # the newest frame now; TimeoutError if older than max_age_ms
        print(camera.frame_info)  # its newest sample's index and device time, lost samples so far

        camera.disconnect()
        ```
    """

    def __init__(self, config: SpectrobotCameraConfig) -> None:
        super().__init__(config)
        self.config = config
        self.spectrogram = config.spectrogram_settings()
        # the window now, not in connect(): it imports scipy.signal (~1 CPU-s, 2-3 s in a loaded process), and
        # a subscription fills while connect() waits, so its first read (and the sidecar's) grows by that much
        _ = self.spectrogram.density_scale
        self._source_cls = config.source.source_class()
        self.spec = config.source.spec()
        self.channels = config.channel_list
        self.channel, self.channel_options = self.channels[0], config.source.channel_options()
        self._source: Source | None = None
        self._subs: list[Subscription] = []
        self._raw: RawRecorder | None = None
        self._listener: Listener | None = None  # while `listen` plays the source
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
        shown = f"channel {self.channel!r}" if len(self.channels) == 1 else f"channels {self.channels!r}"
        return f"SpectrobotCamera({self.spec.type} {self.spec.address}, {shown})"

    @property
    def _sub(self) -> Subscription | None:
        """The first channel's subscription."""
        return self._subs[0] if self._subs else None

    # ---- lifecycle ----------------------------------------------------------------------------
    @property
    def is_connected(self) -> bool:
        return self._connected

    @check_if_already_connected
    def connect(self, warmup: bool = True) -> None:
        """Open the source (shared per device) and return once the first frame is ready. With `warmup`
        (LeRobot's default) that first frame already shows a full image history, like every later one:
        sources that can supply their recent past do so at once; for the others connect() waits for it
        (about one image span, logged), then `warmup_s` more."""
        history = self.spectrogram.history * self.config.decimate if warmup else 0
        source = acquire_source(self.spec, self._source_cls)
        subs: list[Subscription] = []
        joined = False
        try:  # everything a failing step leaves behind is undone: subscriptions, clock, sidecar, the user
            seconds = max(10.0, 2 * self.spectrogram.seconds)
            for channel in self.channels:
                subs.append(source.subscribe(channel, self.channel_options, max_seconds=seconds, history=history))
                check_rate(subs[-1], self.config.sample_rate, str(self))
            self._maker = FrameMaker(self.config, [sub.unit for sub in subs], str(self))
            self.unit = self._maker.unit
            if self.config.raw_dir is not None:
                self._raw = RawRecorder(self.config.raw_dir, str(self), self.config,
                                        [RawChannel(s.channel.name, s.unit, s.sample_rate, s.channel.storage.dtype,
                                                    s.channel.storage.scale, s.channel.storage.offset)
                                         for s in subs])
            self._source, self._subs = source, subs
            self._frame, self._info, self._consumed, self._error = None, None, 0, None
            self._frames = 0
            self._last_tick = time.perf_counter()
            self._connected = True
            self._tick()  # here, not a tick later: a source that supplied its recent past gives the first frame now
            frame_clock.join(self._fps, self._tick, self._tick_failed)
            joined = True
            # the first tick also turns a backfilled history into columns: allow for it (1 s per million samples)
            first_frame_s = FIRST_FRAME_TIMEOUT_S + 2.0 / self._fps + history * len(subs) / 1e6
            self._wait_for_frame(0, first_frame_s, record=False)
            if warmup:
                self._wait_for_history()
                if self.config.warmup_s:
                    time.sleep(self.config.warmup_s)
            log.info("%s connected.", self)
            if self.config.listen is not None:  # on the camera's shared connection: no second one
                listen = self.config.listen
                self._listener = Listener(listen, self.config.source, self.channel, self.config.listen_band(listen))
                self._listener.start()
        except BaseException:
            self._listener = None
            self._connected = False
            if joined:
                frame_clock.leave(self._fps, self._tick)
            for sub in subs:
                source.unsubscribe(sub)
            release_source(source)
            if self._raw is not None:
                self._raw.close()
            self._source, self._subs, self._raw = None, [], None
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
                    raise fresh_error(self._error)
                remaining = deadline - time.perf_counter()
                if remaining <= 0 or not self._connected:
                    have = self._info.columns if self._info else 0
                    raise TimeoutError(f"{self}: the image history did not fill within {bound:.1f} s "
                                       f"({have} of {s.width} columns); is the device delivering "
                                       f"{s.sample_rate:g} S/s?")
                self._cond.wait(remaining)

    @check_if_not_connected
    def disconnect(self) -> None:
        if self._listener is not None:
            self._listener.stop()
            self._listener = None
        frame_clock.leave(self._fps, self._tick)
        self._connected = False
        with self._cond:
            self._cond.notify_all()
        if self._source is not None:
            for sub in self._subs:
                self._source.unsubscribe(sub)
            release_source(self._source)
        if self._raw is not None:
            self._raw.close()
        self._source, self._subs, self._raw = None, [], None
        log.info("%s disconnected.", self)

    # ---- the worker ---------------------------------------------------------------------------
    def _tick(self) -> None:
        """One frame period: feed what arrived to the frame maker and publish a frame if anything did."""
        assert self._subs and self._maker is not None
        self._last_tick = time.perf_counter()  # read_latest tells a starved process from a silent device
        arrived = []
        try:
            for sub in self._subs:
                arrived.append(sub.read(timeout=0.0))
        except Exception as exc:  # the source's fault: keep it for the readers, retry next tick
            with self._cond:
                self._error = exc
                self._cond.notify_all()
            return
        if not any(arrived):
            return
        for k, blocks in enumerate(arrived):
            if self._raw is not None:
                self._raw.blocks(k, blocks)
            for first_index, _, data in contiguous_runs([(b.first_index, None, b.data) for b in blocks]):
                self._maker.push(data, first_index, k)
        self._frames += 1
        newest = next(blocks[-1] for blocks in arrived if blocks)
        self._publish(self._frames, newest)

    def _tick_failed(self, exc: Exception) -> None:
        """A tick raised (a bug, logged once by the clock): the readers get it, as they get a source's fault."""
        with self._cond:
            self._error = exc
            self._cond.notify_all()

    def _publish(self, number: int, newest: Any) -> None:
        maker = self._maker
        assert maker is not None
        newest_indices = tuple(c.newest_index if c.newest_index is not None else -1 for c in maker.channels)
        info = FrameInfo(
            frame=number,
            timestamp=time.perf_counter(),
            newest_index=newest_indices[0],
            device_time=newest.device_time + (len(newest.data) - 1) / newest.sample_rate,
            lost_samples=maker.lost_samples,
            discontinuities=maker.discontinuities,
            columns=maker.columns,
            source_stats=dict(stats) if (stats := getattr(self._source, "stats", None)) else None,
            newest_indices=newest_indices,
        )
        image = maker.image()
        with self._cond:
            self._frame, self._info, self._error = image, info, None
            self._cond.notify_all()
        if self._raw is not None:
            self._raw.frame(number, newest_indices, info.device_time, time.monotonic(), info.lost_samples)

    # ---- reading ------------------------------------------------------------------------------
    def _wait_for_frame(self, after: int, timeout_s: float, record: bool = True, call: str = "read") -> np.ndarray:
        """The newest frame numbered above `after`, waiting up to `timeout_s`. A fault the source reports
        wins over an older frame not yet returned: a frame from before an outage is not news."""
        deadline = time.perf_counter() + timeout_s
        if record and self._raw is not None:
            self._raw.check()  # a sidecar that stopped writing is said now, not found after the recording
        with self._cond:
            while True:
                if self._error is not None:
                    raise fresh_error(self._error)
                if not self._connected:
                    raise DeviceNotConnectedError(f"{self} was disconnected while a read waited for a frame")
                if self._info is not None and self._info.frame > after:
                    break
                remaining = deadline - time.perf_counter()
                if remaining <= 0:
                    raise TimeoutError(f"{self}: no new frame within {timeout_s * 1e3:.0f} ms "
                                       f"(is the device streaming?)")
                self._cond.wait(remaining)
            assert self._frame is not None
            self._consumed = self._info.frame
            if record and self._raw is not None:
                self._raw.delivered(self._info.frame, call)
            return self._frame

    @check_if_not_connected
    def read(self) -> np.ndarray:
        """The next frame made after this call (blocks up to 10 frame periods, at least 1 s)."""
        with self._cond:
            current = self._info.frame if self._info else 0
        return self._wait_for_frame(current, max(1.0, 10.0 / self._fps))

    @check_if_not_connected
    def async_read(self, timeout_ms: float = 200) -> np.ndarray:
        """The newest frame not yet returned by read/async_read, waiting up to `timeout_ms` for one."""
        return self._wait_for_frame(self._consumed, timeout_ms / 1e3, call="async_read")

    @check_if_not_connected
    def read_latest(self, max_age_ms: int = 500) -> np.ndarray:
        """The newest frame, without waiting. Raises the source's error if it reported one, or
        TimeoutError if the newest frame is older than `max_age_ms` (a silent device)."""
        with self._cond:
            frame, info, error = self._frame, self._info, self._error
        if error is not None:
            raise fresh_error(error)
        if frame is None or info is None:
            raise RuntimeError(f"{self} has not produced a frame yet")
        now = time.perf_counter()
        age_ms = (now - info.timestamp) * 1e3
        if age_ms > max_age_ms:
            source = self._source  # None only if disconnect() runs beside this read
            since_poll_ms, poll_s = ((now - source.last_poll) * 1e3, source.poll_interval_s) if source else (0.0, 1.0)
            raise TimeoutError(f"{self}: newest frame is {age_ms:.0f} ms old (max_age_ms={max_age_ms}); "
                               + stale_cause((now - self._last_tick) * 1e3, self._fps, since_poll_ms, poll_s))
        if self._raw is not None:
            self._raw.check()
            self._raw.delivered(info.frame, "read_latest")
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
        """Every source each backend can reach now, as cameras (`found_camera`); a backend whose SDK is
        missing is skipped."""
        found: list[dict[str, Any]] = []
        for source_type, config_cls in source_types().items():
            try:
                found += [found_camera(source_type, entry) for entry in config_cls.source_class().find()]
            except SourceSdkMissingError as exc:
                log.info("spectrobot source %r unavailable: %s", source_type, exc)
            except Exception as exc:  # one backend's failure must not hide the others
                log.warning("spectrobot source %r: discovery failed: %s: %s", source_type, type(exc).__name__, exc)
        return found


def found_camera(source_type: str, entry: Mapping[str, Any]) -> dict[str, Any]:
    """A device a backend's `find()` reached, as a camera: `type` spectrobot, `source` the backend's name, the
    backend's own fields, and `config`, the camera mapping ready for `--robot.cameras`."""
    fields = {key: value for key, value in entry.items() if key != "settings"}
    return {"type": "spectrobot", "source": source_type, **fields,
            "config": {"type": "spectrobot", "source": dict(entry["settings"])}}
