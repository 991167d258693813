"""Camera frames made again from a raw sidecar: the frame a camera delivered, at its exact newest sample,
with the original settings or any others.

A frame is the frame maker's state after every sample up to the frame's newest index has been pushed, so
streaming the session's samples forward and taking the image at each frame's newest index reproduces the
camera's frames byte for byte (the engine is block-size invariant), and with other settings gives the
frame those settings would have made at that same instant.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from .config import SpectrobotCameraConfig
from .frames import FrameMaker
from .sidecar import RawSession


@dataclass(frozen=True)
class Delivery:
    """One frame a camera handed out: which session, which frame, and the newest index per channel."""

    session: int
    frame: int
    newest: tuple[int, ...]
    host_monotonic: float


def deliveries(sessions: list[RawSession]) -> list[Delivery]:
    """Every delivered frame of every session, in order."""
    out = []
    for k, session in enumerate(sessions):
        frames = {f["frame"]: f for f in session.frames}
        channels = len(session.channels)
        for d in session.deliveries:
            f = frames.get(d["frame"])
            if f is None:  # the frame log was cut (a killed recording): the delivery cannot be placed
                continue
            out.append(Delivery(k, d["frame"], tuple(f[f"newest_index_{c}"] for c in range(channels)),
                                d["host_monotonic"]))
    return out


class _ChannelStream:
    """One channel's samples, read forward chunk by chunk (only the current chunk is in memory)."""

    def __init__(self, session: RawSession, channel: int) -> None:
        self._chunks = iter(session.stream(channel))
        self._data, self._first = np.empty(0), 0

    def take(self, start: int, stop: int) -> list[tuple[np.ndarray, int]]:
        """The known samples with indices in [start, stop), as (samples, first index) runs."""
        out = []
        while True:
            end = self._first + len(self._data)
            a, b = max(start, self._first), min(stop, end)
            if b > a:
                out.append((self._data[a - self._first:b - self._first], a))
            if end >= stop:
                return out
            try:
                self._data, self._first = next(self._chunks)
            except StopIteration:
                self._data, self._first = np.empty(0), end
                return out


class SessionRenderer:
    """Frames of one session at given newest indices, made by streaming its samples forward chunk by chunk
    (memory: one chunk per channel, whatever the recording's length). A cache keeps the recent frames, so a
    search may step back a little; further back starts the stream over."""

    def __init__(self, session: RawSession, config: SpectrobotCameraConfig, cache: int = 64) -> None:
        self.config = config
        self._session = session
        self._channels = len(session.channels)
        self._units = [c.unit for c in session.channels]
        self._cache: OrderedDict[tuple[int, ...], np.ndarray] = OrderedDict()
        self._size = cache
        self._restart()

    def _restart(self) -> None:
        self._maker = FrameMaker(self.config, self._units)
        self._streams = [_ChannelStream(self._session, c) for c in range(self._channels)]
        self._pushed: list[int | None] = [None] * self._channels  # next source index to push, per channel

    def image(self, newest: tuple[int, ...]) -> np.ndarray:
        """The frame showing every sample up to `newest` (per channel)."""
        if newest in self._cache:
            self._cache.move_to_end(newest)
            return self._cache[newest]
        if any(p is not None and n + 1 < p for n, p in zip(newest, self._pushed, strict=True)):
            self._restart()  # further back than the stream: start over (rare: the cache covers searches)
        for c, n in enumerate(newest):
            start = self._pushed[c] if self._pushed[c] is not None else -(1 << 62)
            if n + 1 > start:
                for data, first in self._streams[c].take(start, n + 1):
                    push_known(self._maker, data, first, c)
                self._pushed[c] = n + 1
        image = self._maker.image()
        self._cache[newest] = image
        if len(self._cache) > self._size:
            self._cache.popitem(last=False)
        return image


def push_known(maker: FrameMaker, chunk: np.ndarray, start: int, channel: int) -> int:
    """Push a stretch of samples, skipping the runs that are not finite (lost samples: NaN in a sidecar's
    filled view, or a file's NaN/inf), so the maker sees them as gaps. Returns how many were skipped."""
    lost = ~np.isfinite(chunk)
    if not lost.any():
        maker.push(chunk, start, channel)
        return 0
    edges = np.flatnonzero(np.diff(np.concatenate(([1], lost.view(np.int8), [1]))))
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        if b > a:
            maker.push(chunk[a:b], start + int(a), channel)
    return int(lost.sum())
