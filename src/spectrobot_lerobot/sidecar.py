"""The raw sidecar: every sample a camera received, every frame it made and every frame it delivered,
kept beside a recording so the tactile video can be re-rendered with other settings later
(`spectrobot-rerender`, `spectrobot-render`).

One folder per camera connection, `<raw_dir>/<UTC time>-<camera>/`, readable with numpy and the csv module
alone (no need for this package):

    meta.json                    the camera config (draccus), each channel's name, unit and rate, the sensor,
                                 the package version, the start time
    ch<k>/chunk-<n>.npy          samples of channel k, each chunk contiguous, in the device's own type where
                                 it converts back exactly (meta.json's channel dtype, scale, offset: value in
                                 the source's unit = (stored - offset) * scale; uint16 ADC codes for the
                                 Teensy, float32 for sound cards), else float64 in the source's unit
    ch<k>/chunks.csv             chunk, first_index, count, device_time (of its first sample), crc32 (of the
                                 stored samples' bytes: replay refuses a chunk changed after recording)
    ch<k>/gaps.csv               first_missing_index, count, cause: samples the device lost ("device") or the
                                 writer could not keep ("writer"); never filled
    frames.csv                   frame, newest_index (per channel), device_time, host_monotonic, host_unix,
                                 lost_samples: every frame the camera made
    deliveries.csv               frame, call, host_monotonic, host_unix: every frame it handed to a caller
                                 (read, async_read, read_latest): LeRobot stores these in its dataset

A writer thread (one per connection) appends: the camera's tick only queues references to the blocks it
read, so streaming costs the control loop a queue put. The queue holds at most `QUEUE_S` of data beyond
each channel's first read (a connect's backfill, any size); a disk slower than that loses counted samples,
never the camera's memory, and a writer that fails makes the camera's next read raise. Chunks are written
every `FLUSH_S` (to a temporary name, then renamed: a killed process leaves only whole chunks) and the csv
files are flushed then, so a killed recording loses at most the last `FLUSH_S` plus what was queued.
"""

from __future__ import annotations

import csv
import json
import logging
import os
import queue
import threading
import time
import zlib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import draccus
import numpy as np

from .sources.base import SampleStorage
from .version import __version__

log = logging.getLogger(__name__)
FLUSH_S = 0.5
QUEUE_S = 5.0  # seconds of data the writer may fall behind before blocks are dropped (and counted)
CLOSE_S = 1.0  # disconnect() waits this long for the writer to empty its queue, then drops the rest
FORMAT = "spectrobot-raw/2"
FORMATS = ("spectrobot-raw/1", FORMAT)  # /1: float64 chunks only, no checksums
FLOAT64 = SampleStorage()


class SidecarError(RuntimeError):
    """A raw sidecar that cannot be written or read: names the folder or file and the cause."""


@dataclass(frozen=True)
class RawChannel:
    name: str
    unit: str
    sample_rate: float
    # the device's own sample type the chunks keep (value = (stored - offset) * scale: SampleStorage)
    dtype: str = "float64"
    scale: float | None = None
    offset: float = 0.0

    @property
    def storage(self) -> SampleStorage:
        return SampleStorage(self.dtype, self.scale, self.offset)


class _DropRun:
    """A run of samples of one channel the writer could not keep (grown while the queue stays full)."""

    def __init__(self, channel: int, first: int, count: int) -> None:
        self.channel, self.first, self.count, self.closed = channel, first, count, False


class RawRecorder:
    """Writes one camera connection's sidecar folder from a background thread.

    The queue to the writer is bounded by `QUEUE_S` seconds of samples: a disk slower than the data costs
    samples (gaps with cause `writer`, logged once), never the camera's memory. A writer that dies keeps its
    error; `check()` raises it so the camera's next read says that the recording is no longer kept."""

    def __init__(self, root: Path, camera: str, config: Any, channels: Sequence[RawChannel],
                 queue_s: float = QUEUE_S) -> None:
        stamp = time.strftime("%Y%m%dT%H%M%S", time.gmtime()) + f".{time.time_ns() % 10**9:09d}"[:7]
        self.folder = Path(root) / f"{stamp}Z-{_safe(camera)}"
        self.folder.mkdir(parents=True, exist_ok=False)
        meta = {"format": FORMAT, "camera": camera, "package_version": __version__, "start_unix": time.time(),
                "config": draccus.encode(config), "channels": [vars(c) for c in channels],
                "sensor": getattr(config, "sensor", None), "unit": getattr(config, "unit", None),
                "sensitivity": getattr(config, "sensitivity", None)}
        (self.folder / "meta.json").write_text(json.dumps(meta, indent=2, default=str) + "\n")
        self._channels = [_ChannelWriter(self.folder / f"ch{k}", c.storage) for k, c in enumerate(channels)]
        self._frames = _Csv(self.folder / "frames.csv", ["frame", *[f"newest_index_{k}" for k in
                                                                     range(len(channels))],
                                                         "device_time", "host_monotonic", "host_unix",
                                                         "lost_samples"])
        self._deliveries = _Csv(self.folder / "deliveries.csv", ["frame", "call", "host_monotonic", "host_unix"])
        self._queue: queue.SimpleQueue[tuple[str, Any] | None] = queue.SimpleQueue()
        self._lock = threading.Lock()
        self._queue_s = queue_s
        self._max_samples = max(1, int(queue_s * sum(c.sample_rate for c in channels)))
        self._max_rows = max(1000, int(queue_s * 1000))  # frame/delivery rows: a few per frame period
        self._queued_samples = 0  # samples queued, less each channel's first read (see blocks())
        self._queued_rows = 0
        self._started: set[int] = set()  # the channels whose first read was queued
        self._open_drops: dict[int, _DropRun] = {}
        self.dropped_samples = 0  # samples the writer could not keep (each in gaps.csv, cause "writer")
        self.dropped_rows = 0  # frame/delivery rows it could not keep
        self.error: BaseException | None = None  # why the writer stopped, if it did
        self._abort = threading.Event()
        self._wake = threading.Event()  # set by close(): the writer empties its queue now
        self._thread = threading.Thread(target=self._run, name=f"spectrobot-raw {camera}", daemon=True)
        self._thread.start()

    # ---- what the camera calls (cheap: a queue put) ---------------------------------------------
    def check(self) -> None:
        """Raise if the writer has stopped: from then on the recording's samples are not kept."""
        if self.error is not None:
            raise SidecarError(f"the raw sidecar stopped writing to {self.folder}: {self.error} "
                               f"({type(self.error).__name__}); the recording's raw samples are no longer kept") \
                from self.error

    def blocks(self, channel: int, blocks: list[Any]) -> None:
        if not blocks:
            return
        n = sum(len(b.data) for b in blocks)
        with self._lock:
            # A channel's first read is a connect's history backfill plus what came while the camera connected
            # (a simulated world's seconds since it started): any size, and not counted against the bound, as
            # the writer has not been behind yet; counted, it made the next reads drop until the writer's first
            # flush (a loaded lerobot-record lost 0.47 s of a 5.6 s backfill). An empty queue takes any one read.
            first = channel not in self._started
            if self.error is None and (first or not self._queued_samples
                                       or self._queued_samples + n <= self._max_samples):
                self._started.add(channel)
                counted = 0 if first else n
                self._queued_samples += counted
                self._open_drops.pop(channel, None)
                self._queue.put(("blocks", (channel, blocks, n, counted)))
                return
            first_drop = self.dropped_samples == 0
            self.dropped_samples += n
            run = self._open_drops.get(channel)
            for b in blocks:  # contiguous drops grow one run: the queue holds one marker per run
                if run is not None and not run.closed and run.first + run.count == b.first_index:
                    run.count += len(b.data)
                else:
                    run = _DropRun(channel, b.first_index, len(b.data))
                    self._open_drops[channel] = run
                    self._queue.put(("dropped", run))
        if first_drop and self.error is None:
            log.warning("the raw sidecar writer of %s is %g s of data behind (is the disk slower than the data?): "
                        "dropping samples, each run listed in gaps.csv with cause 'writer'; the count is logged at "
                        "disconnect", self.folder, self._queue_s)

    def _row(self, kind: str, values: list[Any]) -> None:
        with self._lock:
            if self.error is not None or self._queued_rows >= self._max_rows:
                self.dropped_rows += 1
                return
            self._queued_rows += 1
        self._queue.put((kind, values))

    def frame(self, frame: int, newest: Sequence[int], device_time: float, monotonic: float, lost: int) -> None:
        self._row("frame", [frame, *newest, repr(device_time), repr(monotonic), repr(time.time()), lost])

    def delivered(self, frame: int, call: str) -> None:
        self._row("delivery", [frame, call, repr(time.monotonic()), repr(time.time())])

    def close(self) -> None:
        """Stop the writer: it writes what is queued within `CLOSE_S`, then drops (and counts) the rest."""
        self._queue.put(None)
        self._wake.set()
        self._thread.join(CLOSE_S)
        if self._thread.is_alive():
            self._abort.set()
            self._thread.join(CLOSE_S)
        if self._thread.is_alive():
            log.warning("the raw sidecar writer of %s is stuck writing (a hung disk?) and was left behind; the "
                        "samples it still held are lost", self.folder)
        if self.dropped_samples or self.dropped_rows:
            log.warning("the raw sidecar %s could not keep %d samples and %d frame/delivery rows (writer behind or "
                        "stopped); the samples are listed in ch<k>/gaps.csv with cause 'writer'", self.folder,
                        self.dropped_samples, self.dropped_rows)

    # ---- the writer thread ---------------------------------------------------------------------
    def _run(self) -> None:
        # wakes every FLUSH_S (or at close) and writes all that was queued: two wakeups a second, not one
        # per queued block and row, which is most of what a sidecar costs the process
        try:
            done = False
            while not done:
                self._wake.wait(FLUSH_S)
                while True:
                    try:
                        item = self._queue.get_nowait()
                    except queue.Empty:
                        break
                    if item is None:
                        done = True
                        break
                    if self._abort.is_set():
                        self._discard(item)
                    else:
                        self._write(item)
                if not self._abort.is_set():
                    self._flush()
        except Exception as exc:  # a full disk must not take the camera down: kept, raised by check()
            self.error = exc
            log.error("the raw sidecar %s stopped writing: %s", self.folder, exc)
            self._drain()
        try:
            for f in (self._frames, self._deliveries, *self._channels):
                f.close()
        except Exception as exc:  # the last flush fails as the first did (full disk): kept, not raised here
            if self.error is None:
                self.error = exc
                log.error("the raw sidecar %s could not write its last data: %s", self.folder, exc)

    def _write(self, item: tuple[str, Any]) -> None:
        kind, payload = item
        if kind == "blocks":
            channel, blocks, _, counted = payload
            self._channels[channel].add(blocks)
            with self._lock:
                self._queued_samples -= counted
        elif kind == "dropped":
            with self._lock:
                payload.closed = True
                first, count = payload.first, payload.count
            self._channels[payload.channel].dropped(first, count)
        elif kind in ("frame", "delivery"):
            (self._frames if kind == "frame" else self._deliveries).row(payload)
            with self._lock:
                self._queued_rows -= 1

    def _discard(self, item: tuple[str, Any]) -> None:
        """At an aborted close: what is still queued is counted as dropped (its gaps still listed)."""
        kind, payload = item
        if kind == "blocks":
            channel, blocks, n, counted = payload
            with self._lock:
                self._queued_samples -= counted
                self.dropped_samples += n
            self._channels[channel].dropped(blocks[0].first_index, blocks[-1].end_index - blocks[0].first_index)
        elif kind == "dropped":
            self._write(item)
        elif kind in ("frame", "delivery"):
            with self._lock:
                self._queued_rows -= 1
                self.dropped_rows += 1

    def _drain(self) -> None:
        """After a writer failure: empty the queue (its blocks are counted as dropped) and stop."""
        while True:
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                return
            if item is None:
                return
            kind, payload = item
            with self._lock:
                if kind == "blocks":
                    self._queued_samples -= payload[3]
                    self.dropped_samples += payload[2]
                elif kind in ("frame", "delivery"):
                    self._queued_rows -= 1
                    self.dropped_rows += 1

    def _flush(self) -> None:
        for c in self._channels:
            c.flush()
        self._frames.flush()
        self._deliveries.flush()


class _Csv:
    def __init__(self, path: Path, header: list[str]) -> None:
        self._file = path.open("w", newline="", encoding="utf-8")
        self._writer = csv.writer(self._file)
        self._writer.writerow(header)
        self._file.flush()

    def row(self, values: list[Any]) -> None:
        self._writer.writerow(values)

    def flush(self) -> None:
        self._file.flush()

    def close(self) -> None:
        if not self._file.closed:
            try:
                self._file.flush()
            finally:
                self._file.close()


class _ChannelWriter:
    """Contiguous runs of one channel, written as .npy chunks with a checksum; index jumps recorded as gaps
    (cause `device`), samples the writer itself dropped too (cause `writer`)."""

    def __init__(self, folder: Path, storage: SampleStorage = FLOAT64) -> None:
        folder.mkdir()
        self.folder = folder
        self._storage = storage
        self._pending: list[Any] = []
        self._next: int | None = None
        self._chunk = 0
        self._chunks = _Csv(folder / "chunks.csv", ["chunk", "first_index", "count", "device_time", "crc32"])
        self._gaps = _Csv(folder / "gaps.csv", ["first_missing_index", "count", "cause"])

    def add(self, blocks: list[Any]) -> None:
        for block in blocks:
            if self._next is not None and block.first_index != self._next:
                self.flush()  # a chunk never spans a gap (or a device restart)
                if block.first_index > self._next:
                    self._gaps.row([self._next, block.first_index - self._next, "device"])
            self._pending.append(block)
            self._next = block.end_index

    def dropped(self, first: int, count: int) -> None:
        """`count` samples from `first` that reached the camera but not the disk."""
        self.flush()
        self._gaps.row([first, count, "writer"])
        if self._next is None or first + count > self._next:
            self._next = first + count  # the next block continues after the drop: no second gap row

    def flush(self) -> None:
        if self._pending:
            first = self._pending[0]
            parts = encode([b.data for b in self._pending], self._storage)
            count = sum(len(p) for p in parts)
            name = f"chunk-{self._chunk:06d}.npy"
            tmp = self.folder / f".{name}.tmp"
            crc = 0
            with tmp.open("wb") as f:  # the .npy header, then each block as it is: no joined copy
                np.lib.format.write_array_header_1_0(f, {"descr": np.lib.format.dtype_to_descr(parts[0].dtype),
                                                         "fortran_order": False, "shape": (count,)})
                for part in parts:
                    raw = memoryview(np.ascontiguousarray(part)).cast("B")
                    crc = zlib.crc32(raw, crc)
                    f.write(raw)
            os.replace(tmp, self.folder / name)
            self._chunks.row([name, first.first_index, count, repr(first.device_time), f"{crc:08x}"])
            self._chunk += 1
            self._pending = []
        self._chunks.flush()
        self._gaps.flush()

    def close(self) -> None:
        try:
            self.flush()
        finally:
            self._chunks.close()
            self._gaps.close()


def encode(parts: list[np.ndarray], storage: SampleStorage) -> list[np.ndarray]:
    """The samples in the device's own type where they convert back exactly (checked), else as float64."""
    if storage.dtype == "float64":
        return [np.asarray(p, dtype=np.float64) for p in parts]
    data = np.concatenate(parts) if len(parts) > 1 else np.asarray(parts[0], dtype=np.float64)
    kind = np.dtype(storage.dtype)
    x = data if storage.scale is None else data / storage.scale
    if storage.offset:
        x = x + storage.offset
    if kind.kind in "iu":
        info = np.iinfo(kind)
        if not len(x) or not (np.isfinite(x).all() and info.min <= x.min() and x.max() <= info.max):
            return [data]
        stored = np.rint(x).astype(kind)
    else:
        stored = x.astype(kind)
    return [stored] if np.array_equal(storage.decode(stored), data) else [data]


def checksum(data: np.ndarray) -> str:
    """CRC-32 of a chunk's samples as stored (their bytes, native order): cheap at any data rate."""
    return f"{zlib.crc32(np.ascontiguousarray(data).view(np.uint8)):08x}"


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name)[:80]


# ---- reading ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Chunk:
    """One chunk file of a channel, as chunks.csv lists it."""

    path: Path
    first_index: int
    count: int
    crc32: str | None  # None in format /1
    storage: SampleStorage = FLOAT64  # how a stored integer or float32 converts to the source's float64

    @property
    def end_index(self) -> int:
        return self.first_index + self.count

    def load(self) -> np.ndarray:
        """The chunk's samples, checked against its row: a truncated, replaced or edited file is refused."""
        try:
            data = np.load(self.path, allow_pickle=False)
        except FileNotFoundError:
            raise SidecarError(f"{self.path}: missing (chunks.csv lists it)") from None
        except (OSError, ValueError, EOFError) as exc:
            raise SidecarError(f"{self.path}: not a readable .npy chunk (truncated or damaged?): {exc}") from None
        if data.ndim != 1 or len(data) != self.count:
            raise SidecarError(f"{self.path}: holds {data.shape} samples, chunks.csv says {self.count} "
                               "(truncated or replaced?)")
        if self.crc32 is not None and checksum(data) != self.crc32:
            raise SidecarError(f"{self.path}: its samples changed after recording (CRC-32 {checksum(data)}, "
                               f"chunks.csv recorded {self.crc32})")
        if data.dtype == np.float64:
            return data
        if data.dtype.kind not in "iuf":
            raise SidecarError(f"{self.path}: holds {data.dtype} samples, not numbers")
        return self.storage.decode(data)


@dataclass
class RawSession:
    """One camera connection's sidecar, read back."""

    folder: Path
    meta: dict[str, Any]
    frames: list[dict[str, Any]]  # every frame made, in order
    deliveries: list[dict[str, Any]]  # every frame delivered, in order

    @property
    def channels(self) -> list[RawChannel]:
        return [RawChannel(**c) for c in self.meta["channels"]]

    def chunks(self, channel: int = 0) -> list[Chunk]:
        """The chunks of `channel` in index order (each row checked; the files are read by `Chunk.load`)."""
        path = self.folder / f"ch{channel}" / "chunks.csv"
        storage = self.channels[channel].storage
        out = []
        for line, r in _read_csv(path, ("chunk", "first_index", "count")):
            try:
                chunk = Chunk(path.parent / r["chunk"], int(r["first_index"]), int(r["count"]), r.get("crc32"),
                              storage)
            except (TypeError, ValueError):
                raise SidecarError(f"{path}: line {line} is not a chunk row: {r}") from None
            if "/" in r["chunk"] or chunk.count < 0:
                raise SidecarError(f"{path}: line {line} is not a chunk row: {r}")
            out.append(chunk)
        return sorted(out, key=lambda c: c.first_index)

    def stream(self, channel: int = 0) -> Iterator[tuple[np.ndarray, int]]:
        """(samples, first index) chunk by chunk, each loaded and verified only when reached."""
        for chunk in self.chunks(channel):
            yield chunk.load(), chunk.first_index

    def samples(self, channel: int = 0) -> tuple[np.ndarray, int]:
        """All samples of `channel` from its first one on, NaN where the device lost them, and the source
        index of the first (the whole channel in memory: for tests and small recordings)."""
        chunks = self.chunks(channel)
        if not chunks:
            return np.empty(0), 0
        first = chunks[0].first_index
        out = np.full(max(c.end_index for c in chunks) - first, np.nan)
        for c in chunks:
            out[c.first_index - first:c.end_index - first] = c.load()
        return out, first

    def gaps(self, channel: int = 0) -> list[tuple[int, int]]:
        path = self.folder / f"ch{channel}" / "gaps.csv"
        try:
            return [(int(r["first_missing_index"]), int(r["count"]))
                    for _, r in _read_csv(path, ("first_missing_index", "count"))]
        except (TypeError, ValueError):
            raise SidecarError(f"{path}: a row is not (first_missing_index, count)") from None

    def config(self) -> Any:
        from .config import SpectrobotCameraConfig

        try:
            return draccus.decode(SpectrobotCameraConfig, self.meta["config"])
        except Exception as exc:
            raise SidecarError(f"{self.folder / 'meta.json'}: its camera config is not valid here: "
                               f"{str(exc).splitlines()[0]}") from None


def _read_csv(path: Path, required: Sequence[str]) -> list[tuple[int, dict[str, Any]]]:
    """(line number, row) of a sidecar csv. A missing file or column is refused, naming it; a last line cut
    mid-way (a killed recording) is dropped, a short line anywhere else is refused."""
    try:
        with path.open(newline="", encoding="utf-8") as f:
            text = f.read()
    except FileNotFoundError:
        raise SidecarError(f"{path}: missing (a raw sidecar folder has meta.json, frames.csv, deliveries.csv and "
                           "ch<k>/chunks.csv)") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SidecarError(f"{path}: unreadable: {exc}") from None
    complete = text.endswith("\n")
    reader = csv.DictReader(text.splitlines())
    missing = [c for c in required if c not in (reader.fieldnames or [])]
    if missing:
        raise SidecarError(f"{path}: no column {', '.join(missing)} (header {reader.fieldnames})")
    rows = list(reader)
    if rows and not complete:
        rows.pop()  # written up to a kill: the last row may be cut
    width = len(reader.fieldnames or [])
    for k, r in enumerate(rows):
        if None in r or any(v is None for v in r.values()) or len(r) != width:
            raise SidecarError(f"{path}: line {k + 2} has not the {width} columns of the header")
    return [(k + 2, r) for k, r in enumerate(rows)]


def read_session(folder: str | Path) -> RawSession:
    folder = Path(folder)
    path = folder / "meta.json"
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SidecarError(f"{path}: missing: {folder} is no raw sidecar folder") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise SidecarError(f"{path}: not readable JSON: {exc}") from None
    if not isinstance(meta, dict) or meta.get("format") not in FORMATS:
        found = meta.get("format") if isinstance(meta, dict) else type(meta).__name__
        raise SidecarError(f"{folder}: not a spectrobot raw sidecar ({' or '.join(FORMATS)}); format={found!r}")
    if not isinstance(meta.get("channels"), list) or not meta["channels"]:
        raise SidecarError(f"{path}: no channel list")
    channels = len(meta["channels"])
    try:
        frames = [{k: (float(v) if k.startswith(("device", "host")) else int(v)) for k, v in r.items()}
                  for _, r in _read_csv(folder / "frames.csv", ["frame", *[f"newest_index_{k}" for k in
                                                                             range(channels)]])]
        deliveries = [{"frame": int(r["frame"]), "call": r["call"], "host_monotonic": float(r["host_monotonic"]),
                       "host_unix": float(r["host_unix"])}
                      for _, r in _read_csv(folder / "deliveries.csv", ("frame", "call", "host_monotonic",
                                                                          "host_unix"))]
    except ValueError as exc:
        raise SidecarError(f"{folder}: frames.csv or deliveries.csv holds a value that is not a number: "
                           f"{exc}") from None
    for k in range(channels):
        if not (folder / f"ch{k}").is_dir():
            raise SidecarError(f"{folder / f'ch{k}'}: missing (meta.json lists {channels} channel(s))")
    return RawSession(folder, meta, frames, deliveries)


def read_sessions(root: str | Path) -> list[RawSession]:
    """Every sidecar folder under `root` (or `root` itself), oldest first."""
    root = Path(root)
    if (root / "meta.json").is_file():
        return [read_session(root)]
    folders = sorted(p.parent for p in root.glob("*/meta.json"))
    if not folders:
        raise SidecarError(f"{root}: no raw sidecar here (a folder with meta.json, or folders of them)")
    return sorted((read_session(f) for f in folders), key=lambda s: s.meta.get("start_unix", 0))
