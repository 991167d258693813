"""What every acquisition backend shares: sample blocks, subscriptions, the reader thread, the registry.

A *source* is one connection to one device. It owns exactly one reader thread that pulls samples from
the device and fans them out, per channel, to *subscriptions* (one per camera). Sources are shared: two
cameras on two channels of one device hold one source, reference counted by the registry below.

Backends subclass `Source` and implement five hooks (`_connect`, `_disconnect`, `_add_channel`,
`_remove_channel`, `_poll`); everything about threads, fan-out, bounded buffering and error delivery
lives here once. Each backend also declares a `SourceConfig` subclass (its fields, defaults and checks),
registered as a draccus choice under the backend's name and importable without the backend's SDK: it is
what a camera config's `source: {type: ..., ...}` decodes into.
"""

from __future__ import annotations

import abc
import importlib
import logging
import threading
import time
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Callable, Hashable, Mapping
from dataclasses import dataclass, field
from types import ModuleType
from typing import Any, ClassVar

import draccus
import numpy as np

from ..checks import number_problem
from ..errors import CameraConfigError, SourceConfigError, SourceLostError, SourceSdkMissingError
from ..limits import MAX_SAMPLE_RATE

log = logging.getLogger(__name__)

DEFAULT_SAMPLE_RATE = 20_000.0  # S/s: the paper's reference condition
RATE_TOLERANCE = 1e-3  # 0.1 %: beyond it a spectrogram's frequency axis would be visibly wrong


def import_sdk(module: str, source_type: str, what: str, install_hint: str) -> ModuleType:
    """A backend's optional SDK, imported when first needed; SourceSdkMissingError naming the source type, the
    SDK and what to install when it (or, an OSError, its native library) is missing."""
    try:
        return importlib.import_module(module)
    except (ImportError, OSError) as exc:
        raise SourceSdkMissingError(f"source type {source_type!r} needs {what}: {install_hint} ({exc})") from exc


def rates_differ(actual: float, wanted: float) -> bool:
    return abs(actual - wanted) > RATE_TOLERANCE * wanted


def check_rate(sub: Subscription, wanted: float, who: str) -> None:
    """The one check of what a device really delivers against the configured `sample_rate`."""
    if rates_differ(sub.sample_rate, wanted):
        raise SourceConfigError(
            f"{who}: the device delivers {sub.sample_rate:g} S/s on {sub.channel.name!r} but sample_rate={wanted:g} "
            f"was configured (tolerance {RATE_TOLERANCE:.1%}); set source.sample_rate: {sub.sample_rate:g}")


def contiguous_runs(blocks: list[tuple[int, Hashable, np.ndarray]]) -> list[tuple[int, Hashable, np.ndarray]]:
    """(first_index, key, samples) runs joined where they continue each other (same key, no index gap):
    one array per run, since every downstream call has a fixed cost."""
    runs: list[tuple[int, Hashable, list[np.ndarray]]] = []
    end = None
    for first, key, data in blocks:
        if runs and first == end and key == runs[-1][1]:
            runs[-1][2].append(data)
        else:
            runs.append((first, key, [data]))
        end = first + len(data)
    return [(first, key, parts[0] if len(parts) == 1 else np.concatenate(parts)) for first, key, parts in runs]


# ---- the typed source configs ---------------------------------------------------------------------
@dataclass(kw_only=True)
class SourceConfig(draccus.ChoiceRegistry, abc.ABC):
    """Where a camera's samples come from: one registered subclass per backend (`type` names it)."""

    channel: int | str = 0  # which channel: an index, or the device's name for it
    sample_rate: float = DEFAULT_SAMPLE_RATE  # S/s; checked against what the device really delivers

    #: "module:Class" of the backend's Source, imported only when a camera connects
    backend: ClassVar[str]
    #: the sensor presets' acquisition chain (sensors.py) this source stands for
    chain: ClassVar[str] = "daq"
    #: the highest rate the backend can deliver, for the config check
    max_rate: ClassVar[float] = MAX_SAMPLE_RATE
    #: what to install for the backend's SDK (empty: nothing beyond this package)
    install_hint: ClassVar[str] = ""
    #: why `find()` may list nothing, and what to try
    nothing_found: ClassVar[str] = "no device answered"
    #: the field naming the device, kept in a config snippet even at its default (None: no such field)
    address_field: ClassVar[str | None] = None
    #: the backend's channel parser, parse(channel, label) -> index, raising SourceConfigError naming `label`
    #: (None: any index >= 0 or name, which the device checks at connect)
    channel_parser: ClassVar[Callable[[Any, str], int] | None] = None

    @property
    def type(self) -> str:
        return self.get_choice_name(self.__class__)

    @classmethod
    def default_choice_name(cls) -> str | None:
        return "simulated"  # `source: {channel: 3}` without a type is the simulated sensor

    def __post_init__(self) -> None:
        problems = self.problems()
        if problems:
            raise CameraConfigError(problems)

    def problems(self) -> list[str]:
        """Every invalid field, each message naming `source.<field>`, the value and what is allowed."""
        problems = self.channel_problems(self.channel)
        if (msg := number_problem("source.sample_rate", self.sample_rate, 0, self.max_rate, low_open=True,
                                  unit="S/s")) is not None:
            problems.append(msg + f" (source type {self.type!r})")
        return problems

    def channel_problems(self, channel: Any, label: str = "source.channel") -> list[str]:
        """What is wrong with `channel` as a channel of this source (empty: nothing), each message naming
        `label` (the camera's `channels` list names its element, e.g. channels[1])."""
        if isinstance(channel, bool) or not isinstance(channel, int | str) or channel == "" or (
                isinstance(channel, int) and channel < 0):
            problems = [f"{label}={channel!r} is invalid for source type {self.type!r}: give an index >= 0 or "
                        "the device's channel name"]
        else:
            problems = []
        if self.channel_parser is not None:
            try:
                self.channel_parser(channel, label)
            except SourceConfigError as exc:
                problems.append(str(exc))
        return problems

    @abstractmethod
    def spec(self) -> SourceSpec:
        """The device connection this config opens (configs with the same spec key share one)."""

    def channel_options(self) -> dict[str, Any]:
        """Per-channel settings handed to the backend's `_add_channel`."""
        return {}

    @classmethod
    def source_class(cls) -> type[Source]:
        module, _, name = cls.backend.partition(":")
        return getattr(importlib.import_module(module), name)


def source_types() -> dict[str, type[SourceConfig]]:
    """Every registered source type (the backends' configs), by name."""
    return dict(SourceConfig.get_known_choices())  # type: ignore[attr-defined]


def source_names() -> list[str]:
    """The registered source types' names, in registration order."""
    return list(source_types())


def channel_index(channel: str | int, count: int, prefixes: tuple[str, ...] = ()) -> int | None:
    """A channel given as 0..count-1, or as text such as '3' or 'ch3' (any case, spaces stripped; each
    prefix in `prefixes` removed in turn): its index, or None when it names none (each backend says why)."""
    if isinstance(channel, bool):
        return None
    text = str(channel).strip().lower()
    for prefix in prefixes:
        text = text.removeprefix(prefix)
    return int(text) if text.isdigit() and int(text) < count else None


@dataclass(frozen=True)
class SampleBlock:
    """Consecutive samples of one channel.

    `first_index` counts samples since the stream started on the device; a jump between two blocks is
    a gap of exactly that many lost samples (a pause has no jump). `device_time` is the device clock,
    in seconds, at the first sample.
    """

    data: np.ndarray  # 1-D float64, in `unit`
    first_index: int
    device_time: float
    sample_rate: float

    @property
    def end_index(self) -> int:
        return self.first_index + len(self.data)


@dataclass(frozen=True)
class SampleStorage:
    """The device's own sample type, for keeping samples exactly in less space (the raw sidecar): the source's
    float64 value is (stored - offset) * scale, computed in float64 in that order (the subtraction skipped
    when offset is 0, the product when scale is None), as the source itself converts them."""

    dtype: str = "float64"
    scale: float | None = None
    offset: float = 0.0

    def decode(self, stored: np.ndarray) -> np.ndarray:
        out = stored.astype(np.float64)
        if self.offset:
            out -= self.offset
        if self.scale is not None:
            out *= self.scale
        return out


@dataclass(frozen=True)
class ChannelInfo:
    """What a backend tells about a channel it agreed to stream."""

    key: Hashable  # the backend's own handle, used in `_publish`
    name: str  # human-readable, e.g. "AI0" or "ch1"
    sample_rate: float
    unit: str
    storage: SampleStorage = SampleStorage()  # how its samples are kept exactly (default: as float64)


@dataclass(frozen=True)
class SourceSpec:
    """Which device connection, and how to open it.

    `type` picks the backend (its SourceConfig's type); `address` identifies the connection (two specs with
    the same type and address share one source); `options` are the device-wide settings, which must agree between the
    cameras that share it.
    """

    type: str
    address: str
    options: Mapping[str, Any] = field(default_factory=dict)

    @property
    def key(self) -> tuple[str, str]:
        return (self.type, self.address)


class Subscription:
    """One consumer's view of one channel: a bounded queue of sample blocks plus the source's error.

    The queue never grows past `max_samples`: when the consumer falls behind, the oldest blocks are
    dropped, and since every block keeps its `first_index`, the consumer sees the drop as a gap of
    exactly the dropped count (`dropped_samples` says how many were ours, not the device's).
    """

    def __init__(self, source: Source, channel: ChannelInfo, max_samples: int) -> None:
        self.source = source
        self.channel = channel
        self.max_samples = max(1, int(max_samples))
        self.dropped_samples = 0
        self._blocks: deque[SampleBlock] = deque()
        self._queued = 0
        self._error: BaseException | None = None
        self._cond = threading.Condition()

    @property
    def sample_rate(self) -> float:
        return self.channel.sample_rate

    @property
    def unit(self) -> str:
        return self.channel.unit

    def put(self, block: SampleBlock) -> None:
        with self._cond:
            self._error = None
            self._blocks.append(block)
            self._queued += len(block.data)
            while self._queued > self.max_samples and len(self._blocks) > 1:
                old = self._blocks.popleft()
                self._queued -= len(old.data)
                self.dropped_samples += len(old.data)
            self._cond.notify_all()

    def fail(self, error: BaseException | None) -> None:
        with self._cond:
            self._error = error
            self._cond.notify_all()

    def space(self) -> int:
        """Samples that fit before the oldest would be dropped (for sources that can wait instead)."""
        with self._cond:
            return self.max_samples - self._queued

    def read(self, timeout: float = 0.0) -> list[SampleBlock]:
        """All queued blocks, oldest first; waits up to `timeout` s for the first. Raises the source's
        error once the queue is empty, so data received before a fault is still delivered."""
        with self._cond:
            if not self._blocks and self._error is None and timeout > 0:
                self._cond.wait(timeout)
            if not self._blocks and self._error is not None:
                raise fresh_error(self._error)
            blocks = list(self._blocks)
            self._blocks.clear()
            self._queued = 0
            return blocks


class Source(ABC):
    """One device connection with one reader thread. Backends implement the `_hooks`."""

    type: ClassVar[str]  # the backend's name, as its SourceConfig's type
    #: How long the reader thread may take to notice a stop request; `_poll` must return this often.
    poll_interval_s: ClassVar[float] = 0.05

    def __init__(self, spec: SourceSpec) -> None:
        self.spec = spec
        self._subs: dict[Hashable, list[Subscription]] = {}
        self._history: dict[Hashable, int] = {}  # samples of recent history kept per channel key
        self._rings: dict[Hashable, deque[SampleBlock]] = {}
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        #: perf_counter() when the reader's last `_poll` returned: a camera tells a stuck or starved reader
        #: (its poll has not returned for many poll intervals) from a device that sends nothing
        self.last_poll = time.perf_counter()

    # ---- what backends implement -------------------------------------------------------------
    @abstractmethod
    def _connect(self) -> None:
        """Open the device (called once, before the reader thread starts). Raise SourceConnectionError
        / SourceConfigError with a message naming the address and the allowed values."""

    @abstractmethod
    def _disconnect(self) -> None:
        """Release the device (called after the reader thread has stopped)."""

    @abstractmethod
    def _add_channel(self, channel: str | int, options: Mapping[str, Any]) -> ChannelInfo:
        """Start streaming `channel` (may be called while the reader runs; hold `self._lock` if the
        backend's state needs it). Raise SourceConfigError listing the available channels."""

    @abstractmethod
    def _remove_channel(self, key: Hashable) -> None:
        """Stop streaming a channel nobody subscribes to any more."""

    @abstractmethod
    def _poll(self) -> None:
        """Reader-thread body: wait at most `poll_interval_s` for data and hand each channel's new
        samples to `_publish`. Raise SourceLostError when the device is gone; the loop reports it to
        every subscriber and keeps polling, so a backend that recovers just publishes again."""

    # ---- for backends --------------------------------------------------------------------------
    def _publish(self, key: Hashable, data: np.ndarray, first_index: int, device_time: float,
                 sample_rate: float) -> None:
        block = SampleBlock(np.asarray(data, dtype=np.float64), int(first_index), float(device_time),
                            float(sample_rate))
        with self._lock:
            subs = list(self._subs.get(key, ()))
            if self._history.get(key):
                self._history_keep(key, block)
        for sub in subs:
            sub.put(block)

    def _history_keep(self, key: Hashable, block: SampleBlock) -> None:
        """Keep the newest `_history[key]` samples (whole blocks) for subscribers that join later."""
        ring = self._rings.setdefault(key, deque())
        if ring and block.first_index < ring[-1].end_index:
            ring.clear()  # the device restarted its count: the old history belongs to another stream
        ring.append(block)
        keep = self._history[key]
        while len(ring) > 1 and ring[-1].end_index - ring[1].first_index >= keep:
            ring.popleft()

    def _history_blocks(self, key: Hashable, samples: int) -> list[SampleBlock]:
        """Blocks holding up to the newest `samples` samples already published on `key`, oldest first
        (called with `_lock` held). A source that can produce its past (a simulation) overrides it."""
        ring = self._rings.get(key, ())
        return [b for b in ring if b.end_index > ring[-1].end_index - samples] if ring else []

    def _history_fill(self, sub: Subscription, samples: int) -> None:
        """Called after `subscribe` (without `_lock`): a source that can make the missing part of a new
        subscriber's history now (a simulated world idling before its first box) does it here."""
        return None

    def _fail_all(self, error: BaseException | None) -> None:
        with self._lock:
            subs = [s for lst in self._subs.values() for s in lst]
        for sub in subs:
            sub.fail(error)

    def _min_space(self, key: Hashable) -> int:
        """Free room in the fullest subscriber of `key` (unpaced sources wait on it instead of dropping)."""
        with self._lock:
            subs = list(self._subs.get(key, ()))
        return min((s.space() for s in subs), default=0)

    @property
    def stopping(self) -> bool:
        return self._stop.is_set()

    # ---- lifecycle (the registry calls these) --------------------------------------------------
    @property
    def name(self) -> str:
        return f"{self.spec.type} {self.spec.address}"

    def open(self) -> None:
        self._connect()
        self._stop.clear()
        self.last_poll = time.perf_counter()
        self._thread = threading.Thread(target=self._run, name=f"spectrobot-{self.name}", daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            if self._thread.is_alive():
                log.warning("reader thread of %s did not stop within 2 s", self.name)
            self._thread = None
        self._disconnect()

    def subscribe(self, channel: str | int, options: Mapping[str, Any] | None = None,
                  max_seconds: float = 10.0, history: int = 0) -> Subscription:
        """A queue of `channel`'s samples holding at most `max_seconds` of them. With `history` > 0 it
        starts with up to that many samples from before the call, where the source has them (what it
        published recently, or what a simulation can make), so a new image need not wait to fill."""
        history = max(0, int(history))
        with self._lock:
            info = self._add_channel(channel, dict(options or {}))
            sub = Subscription(self, info, max_samples=max(int(max_seconds * info.sample_rate), 2 * history))
            if history:
                self._history[info.key] = max(self._history.get(info.key, 0), history)
                for block in self._history_blocks(info.key, history):
                    sub.put(block)
            self._subs.setdefault(info.key, []).append(sub)
        if history:
            self._history_fill(sub, history)
        return sub

    def unsubscribe(self, sub: Subscription) -> None:
        with self._lock:
            subs = self._subs.get(sub.channel.key, [])
            if sub in subs:
                subs.remove(sub)
            if not subs and sub.channel.key in self._subs:
                del self._subs[sub.channel.key]
                self._history.pop(sub.channel.key, None)
                self._rings.pop(sub.channel.key, None)
                self._remove_channel(sub.channel.key)

    def _run(self) -> None:
        failed = False
        while not self._stop.is_set():
            try:
                self._poll()
                self.last_poll = time.perf_counter()
                failed = False
            except Exception as exc:  # a backend fault reaches every consumer, then we retry
                self.last_poll = time.perf_counter()
                if not isinstance(exc, SourceLostError | ConnectionError):
                    log.exception("reader of %s failed", self.name)
                if not failed:
                    log.warning("%s: %s", self.name, exc)
                failed = True
                self._fail_all(exc)
                self._stop.wait(self.poll_interval_s)

    # ---- discovery -----------------------------------------------------------------------------
    @classmethod
    def find(cls) -> list[dict[str, Any]]:
        """What this backend can reach right now, one dict per device/channel, for `find_cameras()`.
        Each dict has at least `id`, `name` and `settings`: the source's settings as a camera's `source:`
        mapping (with its `type`), ready to use. SourceSdkMissingError when the backend's SDK is missing."""
        return []


# ---- the registry: one shared connection per device ---------------------------------------------
@dataclass
class _Entry:
    source: Source
    users: int
    opened: threading.Event = field(default_factory=threading.Event)  # set once open() ended, either way
    failure: BaseException | None = None


_registry: dict[tuple[str, str], _Entry] = {}
_registry_lock = threading.Lock()  # guards the table only: never held while a device opens or closes


def fresh_error(error: BaseException) -> BaseException:
    """A new exception like `error` (same type and message), chained to it. Raising the one stored object
    again and again would grow its traceback by a frame per raise, without bound."""
    try:
        new = type(error)(*error.args)
    except Exception:  # an exception class with another constructor: keep the message
        new = RuntimeError(str(error))
    new.__cause__ = error
    return new


def acquire_source(spec: SourceSpec, factory: Callable[[SourceSpec], Source]) -> Source:
    """The open source for `spec`, opening it on first use. Device-wide options must match. A device that
    takes seconds to open (a handshake) delays only the cameras of that device."""
    with _registry_lock:
        entry = _registry.get(spec.key)
        if entry is not None:
            if dict(entry.source.spec.options) != dict(spec.options):
                raise SourceConfigError(
                    f"{spec.type} {spec.address!r} is already open with settings "
                    f"{dict(entry.source.spec.options)}; a second camera asked for {dict(spec.options)}. "
                    "Cameras sharing one device must agree on its device-wide settings.")
            entry.users += 1
            opener = False
        else:
            entry = _registry[spec.key] = _Entry(factory(spec), 1)
            opener = True
    if opener:
        try:
            entry.source.open()
        except BaseException as exc:
            with _registry_lock:
                _registry.pop(spec.key, None)
                entry.failure = exc
            entry.opened.set()
            raise
        entry.opened.set()
        return entry.source
    entry.opened.wait()
    if entry.failure is not None:
        raise fresh_error(entry.failure)
    return entry.source


def release_source(source: Source) -> None:
    """Drop one user; the last one closes the connection."""
    with _registry_lock:
        entry = _registry.get(source.spec.key)
        if entry is None or entry.source is not source:
            return
        entry.users -= 1
        if entry.users > 0:
            return
        del _registry[source.spec.key]
    source.close()


def open_sources() -> dict[tuple[str, str], int]:
    """Open (or opening) connections and their user counts (for tests and diagnostics)."""
    with _registry_lock:
        return {k: e.users for k, e in _registry.items()}
