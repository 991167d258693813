"""The raw sidecar: every sample a camera received, every frame it made and every frame it delivered,
kept beside a recording so the tactile video can be re-rendered with other settings later
(`spectrobot-rerender`, `spectrobot-render`).

One folder per camera connection, `<raw_dir>/<UTC time>-<camera>/`, readable with numpy and the csv module
alone (no need for this package):

    meta.json                    the camera config (draccus), each channel's name, unit and rate, the sensor,
                                 the package version, the start time
    ch<k>/chunk-<n>.npy          float64 samples of channel k in the source's unit, each chunk contiguous
    ch<k>/chunks.csv             chunk, first_index, count, device_time (of its first sample)
    ch<k>/gaps.csv               first_missing_index, count: what the device lost (never filled)
    frames.csv                   frame, newest_index (per channel), device_time, host_monotonic, host_unix,
                                 lost_samples: every frame the camera made
    deliveries.csv               frame, call, host_monotonic, host_unix: every frame it handed to a caller
                                 (read, async_read, read_latest): LeRobot stores these in its dataset

A writer thread (one per connection) appends: the camera's tick only queues references to the blocks it
read, so streaming costs the control loop a queue put. Chunks are written every `FLUSH_S` (to a temporary
name, then renamed: a killed process leaves only whole chunks) and the csv files are flushed then, so a
killed recording loses at most the last `FLUSH_S` plus what was queued.
"""

from __future__ import annotations

import csv
import json
import logging
import os
import queue
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import draccus
import numpy as np

log = logging.getLogger(__name__)
FLUSH_S = 0.5
FORMAT = "spectrobot-raw/1"


@dataclass(frozen=True)
class RawChannel:
    name: str
    unit: str
    sample_rate: float


class RawRecorder:
    """Writes one camera connection's sidecar folder from a background thread."""

    def __init__(self, root: Path, camera: str, config: Any, channels: Sequence[RawChannel]) -> None:
        from . import __version__

        stamp = time.strftime("%Y%m%dT%H%M%S", time.gmtime()) + f".{time.time_ns() % 10**9:09d}"[:7]
        self.folder = Path(root) / f"{stamp}Z-{_safe(camera)}"
        self.folder.mkdir(parents=True, exist_ok=False)
        meta = {"format": FORMAT, "camera": camera, "package_version": __version__, "start_unix": time.time(),
                "config": draccus.encode(config), "channels": [vars(c) for c in channels],
                "sensor": getattr(config, "sensor", None), "unit": getattr(config, "unit", None),
                "sensitivity": getattr(config, "sensitivity", None)}
        (self.folder / "meta.json").write_text(json.dumps(meta, indent=2, default=str) + "\n")
        self._channels = [_ChannelWriter(self.folder / f"ch{k}") for k in range(len(channels))]
        self._frames = _Csv(self.folder / "frames.csv", ["frame", *[f"newest_index_{k}" for k in
                                                                     range(len(channels))],
                                                         "device_time", "host_monotonic", "host_unix",
                                                         "lost_samples"])
        self._deliveries = _Csv(self.folder / "deliveries.csv", ["frame", "call", "host_monotonic", "host_unix"])
        self._queue: queue.SimpleQueue[tuple[str, Any] | None] = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._run, name=f"spectrobot-raw {camera}", daemon=True)
        self._thread.start()

    # ---- what the camera calls (cheap: a queue put) ---------------------------------------------
    def blocks(self, channel: int, blocks: list[Any]) -> None:
        if blocks:
            self._queue.put(("blocks", (channel, blocks)))

    def frame(self, frame: int, newest: Sequence[int], device_time: float, monotonic: float, lost: int) -> None:
        self._queue.put(("frame", [frame, *newest, repr(device_time), repr(monotonic), repr(time.time()), lost]))

    def delivered(self, frame: int, call: str) -> None:
        self._queue.put(("delivery", [frame, call, repr(time.monotonic()), repr(time.time())]))

    def close(self) -> None:
        self._queue.put(None)
        self._thread.join(2.0)
        if self._thread.is_alive():
            log.warning("the raw sidecar writer of %s did not finish within 2 s", self.folder)

    # ---- the writer thread ---------------------------------------------------------------------
    def _run(self) -> None:
        next_flush = time.monotonic() + FLUSH_S
        try:
            while True:
                try:
                    item = self._queue.get(timeout=max(0.0, next_flush - time.monotonic()))
                except queue.Empty:
                    item = ("flush", None)
                if item is None:
                    break
                kind, payload = item
                if kind == "blocks":
                    channel, blocks = payload
                    self._channels[channel].add(blocks)
                elif kind == "frame":
                    self._frames.row(payload)
                elif kind == "delivery":
                    self._deliveries.row(payload)
                if time.monotonic() >= next_flush:
                    self._flush()
                    next_flush = time.monotonic() + FLUSH_S
        except Exception:  # a full disk must not take the camera down; it is logged and recording stops
            log.exception("the raw sidecar %s stopped writing", self.folder)
        finally:
            self._flush()
            for f in (self._frames, self._deliveries, *self._channels):
                f.close()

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
        self._file.close()


class _ChannelWriter:
    """Contiguous runs of one channel, written as .npy chunks; index jumps recorded as gaps."""

    def __init__(self, folder: Path) -> None:
        folder.mkdir()
        self.folder = folder
        self._pending: list[Any] = []
        self._next: int | None = None
        self._chunk = 0
        self._chunks = _Csv(folder / "chunks.csv", ["chunk", "first_index", "count", "device_time"])
        self._gaps = _Csv(folder / "gaps.csv", ["first_missing_index", "count"])

    def add(self, blocks: list[Any]) -> None:
        for block in blocks:
            if self._next is not None and block.first_index != self._next:
                self.flush()  # a chunk never spans a gap (or a device restart)
                if block.first_index > self._next:
                    self._gaps.row([self._next, block.first_index - self._next])
            self._pending.append(block)
            self._next = block.end_index

    def flush(self) -> None:
        if self._pending:
            first = self._pending[0]
            data = np.concatenate([b.data for b in self._pending])
            name = f"chunk-{self._chunk:06d}.npy"
            tmp = self.folder / f".{name}.tmp"
            with tmp.open("wb") as f:
                np.save(f, data)
            os.replace(tmp, self.folder / name)
            self._chunks.row([name, first.first_index, len(data), repr(first.device_time)])
            self._chunk += 1
            self._pending = []
        self._chunks.flush()
        self._gaps.flush()

    def close(self) -> None:
        self.flush()
        self._chunks.close()
        self._gaps.close()


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name)[:80]


# ---- reading ------------------------------------------------------------------------------------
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

    def samples(self, channel: int = 0) -> tuple[np.ndarray, int]:
        """All samples of `channel` from its first one on, NaN where the device lost them, and the source
        index of the first."""
        rows = _read_csv(self.folder / f"ch{channel}" / "chunks.csv")
        if not rows:
            return np.empty(0), 0
        first = int(rows[0]["first_index"])
        end = max(int(r["first_index"]) + int(r["count"]) for r in rows)
        out = np.full(end - first, np.nan)
        for r in rows:
            start = int(r["first_index"]) - first
            out[start:start + int(r["count"])] = np.load(self.folder / f"ch{channel}" / r["chunk"])
        return out, first

    def gaps(self, channel: int = 0) -> list[tuple[int, int]]:
        return [(int(r["first_missing_index"]), int(r["count"]))
                for r in _read_csv(self.folder / f"ch{channel}" / "gaps.csv")]

    def config(self) -> Any:
        from .config import SpectrobotCameraConfig

        return draccus.decode(SpectrobotCameraConfig, self.meta["config"])


def _read_csv(path: Path) -> list[dict[str, Any]]:
    if not path.is_file():
        return []
    with path.open(newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def read_session(folder: str | Path) -> RawSession:
    folder = Path(folder)
    meta = json.loads((folder / "meta.json").read_text())
    if meta.get("format") != FORMAT:
        raise ValueError(f"{folder}: not a spectrobot raw sidecar ({FORMAT}); format={meta.get('format')!r}")
    frames = [{k: (float(v) if k.startswith(("device", "host")) else int(v)) for k, v in r.items()}
              for r in _read_csv(folder / "frames.csv")]
    deliveries = [{"frame": int(r["frame"]), "call": r["call"], "host_monotonic": float(r["host_monotonic"]),
                   "host_unix": float(r["host_unix"])} for r in _read_csv(folder / "deliveries.csv")]
    return RawSession(folder, meta, frames, deliveries)


def read_sessions(root: str | Path) -> list[RawSession]:
    """Every sidecar folder under `root` (or `root` itself), oldest first."""
    root = Path(root)
    if (root / "meta.json").is_file():
        return [read_session(root)]
    folders = sorted(p.parent for p in root.glob("*/meta.json"))
    if not folders:
        raise FileNotFoundError(f"{root}: no raw sidecar here (a folder with meta.json, or folders of them)")
    return sorted((read_session(f) for f in folders), key=lambda s: s.meta["start_unix"])
