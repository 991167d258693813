"""One thread that ticks every connected camera of one frame rate.

A camera per thread made eight 200 kS/s cameras spend a fifth of their CPU waking up and contending for
the GIL; ticking them in turn from one thread does the same work with one wake-up per frame. The clock
starts with its first camera and stops, within a tick, when its last one leaves.

A tick that raises (a bug) does not stop the other cameras' frames: its error goes to the member's
`on_error` (the camera hands it to its readers) on every tick, and is logged once, with its traceback,
until a tick of that member succeeds again; a persistent fault never logs 30 tracebacks a second.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

log = logging.getLogger(__name__)
_clocks: dict[float, FrameClock] = {}
_clocks_lock = threading.Lock()


@dataclass(eq=False)
class _Member:
    tick: Callable[[], None]
    on_error: Callable[[Exception], None] | None = None
    failing: bool = False  # the last tick raised: said already


class FrameClock:
    def __init__(self, fps: float) -> None:
        self.period = 1.0 / fps
        self._members: list[_Member] = []
        self._lock = threading.Lock()  # held while a member ticks: leave() waits for its tick to end
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"spectrobot-frames-{fps:g}fps", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        next_tick = time.perf_counter()
        while not self._stop.is_set():
            with self._lock:
                for member in list(self._members):
                    self._tick(member)
            next_tick += self.period
            delay = next_tick - time.perf_counter()
            if delay < 0:  # fell behind (slow machine): skip the missed ticks, never burst
                next_tick = time.perf_counter()
                delay = 0.0
            self._stop.wait(delay)


    @staticmethod
    def _tick(member: _Member) -> None:
        try:
            member.tick()
        except Exception as exc:  # one camera's bug must not stop the others' frames
            if not member.failing:
                log.exception("spectrobot: a camera's frame tick failed (%s: %s); its readers get the error, "
                              "logged again only after a tick succeeds", type(exc).__name__, exc)
            member.failing = True
            if member.on_error is not None:
                member.on_error(exc)
        else:
            member.failing = False


def join(fps: float, tick: Callable[[], None], on_error: Callable[[Exception], None] | None = None) -> None:
    """Call `tick()` once per frame period from the clock of `fps`, from the next tick on; an exception it
    raises goes to `on_error` (logged once while it lasts)."""
    with _clocks_lock:
        clock = _clocks.get(fps)
        if clock is None:
            clock = _clocks[fps] = FrameClock(fps)
        with clock._lock:
            clock._members.append(_Member(tick, on_error))


def leave(fps: float, tick: Callable[[], None]) -> None:
    """Stop calling `tick`; returns once it is not running. The last member stops the clock's thread."""
    with _clocks_lock:
        clock = _clocks.get(fps)
        if clock is None:
            return
        with clock._lock:
            clock._members = [m for m in clock._members if m.tick != tick]
            empty = not clock._members
        if empty:
            del _clocks[fps]
            clock._stop.set()
    if empty:
        clock._thread.join(timeout=1.0)
