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


class SessionRenderer:
    """Frames of one session at given newest indices, made by streaming its samples forward (a cache keeps
    the recent ones, so a search may step back a little)."""

    def __init__(self, session: RawSession, config: SpectrobotCameraConfig, cache: int = 4096) -> None:
        self.config = config
        self._data = [session.samples(c) for c in range(len(session.channels))]
        self._units = [c.unit for c in session.channels]
        self._cache: OrderedDict[tuple[int, ...], np.ndarray] = OrderedDict()
        self._size = cache
        self._restart()

    def _restart(self) -> None:
        self._maker = FrameMaker(self.config, self._units)
        self._pushed = [first for _, first in self._data]  # next source index to push, per channel

    def image(self, newest: tuple[int, ...]) -> np.ndarray:
        """The frame showing every sample up to `newest` (per channel)."""
        if newest in self._cache:
            self._cache.move_to_end(newest)
            return self._cache[newest]
        if any(n + 1 < p for n, p in zip(newest, self._pushed, strict=True)):
            self._restart()  # further back than the stream: start over (rare: the cache covers searches)
        for c, ((samples, first), n) in enumerate(zip(self._data, newest, strict=True)):
            start, stop = self._pushed[c], n + 1
            if stop > start:
                chunk = samples[start - first: stop - first]
                self._push_known(c, chunk, start)
                self._pushed[c] = stop
        image = self._maker.image()
        self._cache[newest] = image
        if len(self._cache) > self._size:
            self._cache.popitem(last=False)
        return image

    def _push_known(self, channel: int, chunk: np.ndarray, start: int) -> None:
        """Push a stretch of samples, skipping the NaN runs the device lost (the maker sees the gaps)."""
        lost = np.isnan(chunk)
        if not lost.any():
            self._maker.push(chunk, start, channel)
            return
        edges = np.flatnonzero(np.diff(np.concatenate(([1], lost.view(np.int8), [1]))))
        for a, b in zip(edges[::2], edges[1::2], strict=True):
            if b > a:
                self._maker.push(chunk[a:b], start + int(a), channel)
