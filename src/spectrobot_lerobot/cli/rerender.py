"""spectrobot-rerender: a recorded LeRobot dataset with its tactile video made again at other camera settings,
from the raw sidecar the camera kept (`raw_dir`) while `lerobot-record` (or `lerobot-rollout`) ran.

The camera cannot see LeRobot's episodes, so the tool finds which delivered frame became which dataset
frame, and verifies it: the frames re-rendered with the recording's own settings must reproduce the
dataset's tactile frames (exactly, or within the video codec's error: `tolerance`), episode by episode; an
episode that does not, or that fits more than one place (featureless or periodic frames), is refused, by
name. The samples the new frames reach beyond what the recorded frames showed are verified by the
chunks' checksums; the sidecar is streamed chunk by chunk, so memory does not grow with its length.
Then every frame is rendered with the new settings at exactly the newest sample its original showed, and
a new dataset is written, identical in everything but the tactile video (states, actions, tasks,
timestamps, the other cameras' frames), losslessly by default.

    spectrobot-rerender --dataset.root=data/shake_sort --raw_dir=data/shake_sort_raw \\
        --camera='{n_fft: 64}' --out_root=data/shake_sort_nfft64
"""

from __future__ import annotations

import hashlib
import shutil
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import draccus
import numpy as np
from tqdm import tqdm

from ..config import SpectrobotCameraConfig, camera_config
from ..dsp.decimate import lowpass
from ..episodes import EPISODES_FILENAME
from ..replay import Delivery, SessionRenderer, deliveries
from ..sidecar import RawSession, read_sessions
from .common import CliError, DatasetRef, check_video_frames, parse_config, run_tool
from .sim_dataset import VideoConfig

PROG = "spectrobot-rerender"
PRESET_FIELDS = ("f_max", "db_min", "db_max", "sensitivity", "unit")


@dataclass
class RerenderConfig:
    dataset: DatasetRef = field(default_factory=DatasetRef)
    raw_dir: Path | None = None  # the camera's raw_dir during that recording
    out_root: Path | None = None  # the new dataset (must not exist yet)
    out_repo_id: str | None = None  # default: the original's with the suffix _rerendered
    camera: dict[str, Any] = field(default_factory=dict)  # the settings to change, e.g. {n_fft: 64, decimate: 10}
    feature: str = "observation.images.tactile"  # the dataset feature the camera recorded
    tolerance: float | None = None  # largest mean grey error accepted against the dataset (None: 0 if lossless, else 3)
    video: VideoConfig = field(default_factory=VideoConfig)  # how the new dataset stores its cameras
    progress: bool = True

    def __post_init__(self) -> None:
        required = (("dataset.root", self.dataset.root), ("raw_dir", self.raw_dir), ("out_root", self.out_root))
        for name, value in required:
            if value is None:
                raise ValueError(f"{name} is required")
        if self.tolerance is not None and not 0 <= self.tolerance <= 64:
            raise ValueError(f"tolerance={self.tolerance!r} is invalid: allowed 0..64 grey levels")
        if "source" in self.camera:
            raise ValueError("camera.source cannot change: the samples are the recorded source's")


def new_camera(original: SpectrobotCameraConfig, changes: dict[str, Any]) -> SpectrobotCameraConfig:
    """The recording's camera with `changes` applied. A change of sensor (or of decimation, which moves the
    Nyquist frequency) lets the preset-filled fields follow unless they are given too."""
    values = draccus.encode(original)
    values.pop("raw_dir", None)
    if "sensor" in changes or "decimate" in changes:
        for name in PRESET_FIELDS if "sensor" in changes else ("f_max",):
            if name not in changes:
                values[name] = None
    values.update(changes)
    return camera_config(values)


def _decoded(item: dict, feature: str) -> np.ndarray:
    return np.round(item[feature].numpy().transpose(1, 2, 0) * 255).astype(np.uint8)


DECODE_BATCH = 64  # frames decoded per forward pass of an episode's video (float32: ~40 MB at 224 x 224)


def _episode_frames(src: Any, episode: int, span: range, feature: str) -> list[np.ndarray]:
    """`feature`'s frames of one episode, as src[i] gives them, decoded in forward passes of the video with
    LeRobot's own decoder at the same timestamps (src[i] opens and seeks every video of the dataset per item)."""
    from lerobot.datasets.video_utils import decode_video_frames, get_safe_default_video_backend

    path = src.root / src.meta.get_video_file_path(episode, feature)
    offset = float(src.meta.episodes[episode][f"videos/{feature}/from_timestamp"])
    times = [offset + float(t) for t in src.hf_dataset.select(span)["timestamp"]]
    backend = get_safe_default_video_backend()  # what LeRobotDataset picks when given none, as here
    frames = []
    for lo in range(0, len(times), DECODE_BATCH):
        batch = decode_video_frames(path, times[lo:lo + DECODE_BATCH], src.tolerance_s, backend)
        frames += [_decoded({feature: image}, feature) for image in batch]
    return frames


def _lossless(info: dict) -> bool:
    video = info.get("info", {})
    return video.get("video.crf") == 0 and video.get("video.pix_fmt") in ("yuvj444p", "yuvj420p", "gbrp")


REFINE_MAX = 32  # an episode with more placements than this after the thumbnails is refused as ambiguous
BLOCK = 16  # pixels per side of the thumbnails that bound a frame's mean error from below


def thumbnail(image: np.ndarray) -> np.ndarray:
    """Block sums of `image` over its number of values: sum(|thumb(a) - thumb(b)|) is a lower bound of the mean
    grey error between a and b (over a block, the mean of |a - b| is at least |the difference of the
    means|), so a placement the thumbnails rule out, the full comparison rules out too."""
    h, w = image.shape[:2]
    rows, cols = np.arange(0, h, BLOCK), np.arange(0, w, BLOCK)
    sums = np.add.reduceat(np.add.reduceat(image.astype(np.float64), rows, axis=0), cols, axis=1)
    return (sums / image.size).ravel()  # over every value, planes included, as the mean error counts them


def digest(image: np.ndarray) -> bytes:
    return hashlib.blake2b(np.ascontiguousarray(image).tobytes(), digest_size=16).digest()


@dataclass
class Match:
    start: int  # index into the deliveries of the episode's first frame
    error: float = 0.0  # mean grey error of the episode's worst frame against its re-render
    max_error: int = 0


def frame_span(config: SpectrobotCameraConfig) -> int:
    """Source samples one frame uses, up to its newest (the decimation filter's reach included)."""
    d = config.decimate
    return config.spectrogram_settings().history * d + (len(lowpass(d)) + d - 2 if d > 1 else 0)


class Aligner:
    """Places each dataset episode on the run of consecutive deliveries that made it, and proves it.

    Every delivery is rendered once with the recording's settings (each session streamed forward, chunk by
    chunk) and kept as a digest and, when lossy, a thumbnail. An episode's candidates are the runs whose
    frames match its frames (digests when lossless, else the thumbnails' lower bound within `tolerance`).
    Episodes are in delivery order and do not overlap: a candidate that leaves no room for the others is
    dropped, and an episode left with more than one placement (a featureless or periodic tactile signal) is
    refused, naming it, unless that order pins it. The placement is then verified frame by frame on the full
    images while writing (`verify`)."""

    def __init__(self, sessions: list[RawSession], original: SpectrobotCameraConfig, tolerance: float,
                 progress: bool = False) -> None:
        self.deliveries = deliveries(sessions)
        self.sessions = sessions
        self.original = original
        self.tolerance = tolerance
        self._session = np.array([d.session for d in self.deliveries], dtype=np.int64)
        renderers = {k: SessionRenderer(s, original, cache=1) for k, s in enumerate(sessions)}
        ids: dict[bytes, int] = {}
        codes, thumbs = [], []
        for d in tqdm(self.deliveries, desc="rendering the recorded frames", unit="frame", file=sys.stderr,
                      disable=None if progress else True):
            image = renderers[d.session].image(d.newest)
            codes.append(ids.setdefault(digest(image), len(ids)))
            if tolerance > 0:
                thumbs.append(thumbnail(image))
        self._ids = ids
        self._codes = np.array(codes, dtype=np.int64)
        self._thumbs = np.array(thumbs) if thumbs else None

    def candidates(self, frames: list[np.ndarray]) -> np.ndarray:
        """First deliveries of every run of len(frames) consecutive deliveries of one session that matches."""
        n, total = len(frames), len(self.deliveries)
        starts = np.arange(max(0, total - n + 1))
        if not n or not len(starts):
            return starts[:0]
        starts = starts[self._session[starts] == self._session[starts + n - 1]]  # sessions are contiguous
        for k, frame in enumerate(frames):
            if not len(starts):
                break
            if self.tolerance == 0:
                starts = starts[self._codes[starts + k] == self._ids.get(digest(frame), -1)]
            else:
                assert self._thumbs is not None
                bound = np.abs(self._thumbs[starts + k] - thumbnail(frame)).sum(axis=1)
                starts = starts[bound <= self.tolerance + 1e-9]
        return starts

    def match(self, episode: int, frames: list[np.ndarray]) -> Match:
        """One episode placed on its own (no other episode to pin it): refused unless unique."""
        candidates = self.refine([self.candidates(frames)], [len(frames)], lambda e, k: frames[k])
        return Match(self.place(candidates, [len(frames)], first=episode)[0])

    def feasible(self, candidates: list[np.ndarray], lengths: list[int], first: int = 0) -> list[np.ndarray]:
        """Each episode's candidates that leave room for the others in order (episodes numbered from
        `first`); refused, naming the episode, where one has none."""
        for e, c in enumerate(candidates):
            if not len(c):
                raise CliError(f"episode {first + e}: its {lengths[e]} tactile frames are not reproduced by the "
                               f"raw sidecar (tolerance {self.tolerance:g} grey levels); the sidecar is not this "
                               "recording's, or the camera settings in its meta.json differ from the recording's")
        earliest_end, end = [], 0  # the earliest placement of episodes 0..e, greedy, and where it ends
        for e, c in enumerate(candidates):
            after = c[c >= end]
            if not len(after):
                raise CliError(f"episode {first + e}: no run of deliveries matches it after the episodes before "
                               "it: the dataset's episodes are not in the sidecar's order")
            end = int(after[0]) + lengths[e]
            earliest_end.append(end)
        latest_start, start = [0] * len(candidates), len(self.deliveries)
        for e in range(len(candidates) - 1, -1, -1):
            c = candidates[e]
            fits = c[c + lengths[e] <= start]
            if not len(fits):
                raise CliError(f"episode {first + e}: no run of deliveries matches it before the episodes after "
                               "it: the dataset's episodes are not in the sidecar's order")
            start = latest_start[e] = int(fits[-1])
        out = []
        for e, c in enumerate(candidates):
            low = earliest_end[e - 1] if e else 0
            high = latest_start[e + 1] if e + 1 < len(candidates) else len(self.deliveries)
            out.append(c[(c >= low) & (c + lengths[e] <= high)])
        return out

    def refine(self, candidates: list[np.ndarray], lengths: list[int],
               frame: Callable[[int, int], np.ndarray]) -> list[np.ndarray]:
        """With a tolerance the thumbnails only bound the error from below: where an episode keeps several
        feasible candidates, each is checked on the full frames (`frame(e, k)`: the dataset's frame k of
        episode e), rendering the deliveries they span once, in order."""
        if self.tolerance == 0:
            return candidates
        feasible = self.feasible(candidates, lengths)
        out = list(candidates)
        for e, c in enumerate(feasible):
            if not 2 <= len(c) <= REFINE_MAX:  # more is featureless: refused as ambiguous without the cost
                continue
            frames = [frame(e, k) for k in range(lengths[e])]
            wanted = sorted({int(s) + k for s in c for k in range(lengths[e])})
            renderers: dict[int, SessionRenderer] = {}
            images = {}
            for i in wanted:
                d = self.deliveries[i]
                renderer = renderers.setdefault(d.session, SessionRenderer(self.sessions[d.session], self.original,
                                                                           cache=1))
                images[i] = renderer.image(d.newest)
            keep = []
            for start in c:
                errors = (np.abs(images[int(start) + k].astype(np.int16) - frames[k].astype(np.int16)).mean()
                          for k in range(lengths[e]))
                if all(err <= self.tolerance for err in errors):
                    keep.append(int(start))
            out[e] = np.array(keep, dtype=np.int64)
        return out

    def place(self, candidates: list[np.ndarray], lengths: list[int], first: int = 0) -> list[int]:
        """The one first delivery of each episode (numbered from `first`), given each one's candidates;
        refused, naming the episode, where none or several remain."""
        placed = []
        for e, feasible in enumerate(self.feasible(candidates, lengths, first)):
            if len(feasible) != 1:
                shown = ", ".join(map(str, feasible[:5])) + (", ..." if len(feasible) > 5 else "")
                raise CliError(
                    f"episode {first + e}: its {lengths[e]} tactile frames match {len(feasible)} placements in "
                    f"the raw sidecar (first deliveries {shown}) and the episode order pins none: the recorded "
                    "tactile frames are featureless or periodic (e.g. all black, from a dB window beside the "
                    "signal), so which samples made them cannot be proven; nothing written")
            placed.append(int(feasible[0]))
        return placed

    def verify(self, episode: int, frame: np.ndarray, image: np.ndarray, match: Match) -> None:
        """The dataset's frame against the recording settings' render at its placement (full images)."""
        diff = np.abs(image.astype(np.int16) - frame.astype(np.int16))
        err = float(diff.mean())
        if err > self.tolerance:
            raise CliError(f"episode {episode}: a frame is off by a mean {err:.3f} grey levels (tolerance "
                           f"{self.tolerance:g}) from its re-render placed at delivery {match.start}; the sidecar "
                           "is not this recording's, or the settings in its meta.json differ from the recording's")
        match.error, match.max_error = max(match.error, err), max(match.max_error, int(diff.max()))

    def check_coverage(self, episode: int, first: Delivery, target: SpectrobotCameraConfig) -> None:
        """Samples the new frames use that no recorded frame showed are verified by their chunks' checksums
        as they are read; a sidecar without checksums (format /1) may not reach back further than the
        recorded frames did."""
        if self.sessions[first.session].meta.get("format") != "spectrobot-raw/1":
            return
        extra = frame_span(target) - frame_span(self.original)
        if extra > 0:
            raise CliError(f"episode {episode}: the new settings use {extra} samples per channel before the "
                           "recorded frames' first, which no recorded frame verifies, and this sidecar (format "
                           "spectrobot-raw/1) has no chunk checksums: keep n_fft x width x decimate within the "
                           "recording's")


def rerender(cfg: RerenderConfig) -> dict[str, Any]:
    from lerobot.configs.video import RGBEncoderConfig
    from lerobot.datasets import LeRobotDataset

    assert cfg.dataset.root is not None and cfg.raw_dir is not None and cfg.out_root is not None
    if cfg.out_root.exists():
        raise CliError(f"out_root={str(cfg.out_root)!r} exists already; give a new folder")
    sessions = read_sessions(cfg.raw_dir)
    original = sessions[0].config()
    try:
        target = new_camera(original, cfg.camera)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    try:
        src = LeRobotDataset(cfg.dataset.repo_id, root=cfg.dataset.root)
    except Exception as exc:
        raise CliError(f"dataset.root={str(cfg.dataset.root)!r} is no readable LeRobot dataset: "
                       f"{' '.join(str(exc).split()) or type(exc).__name__}") from None
    if cfg.feature not in src.meta.features:
        raise CliError(f"feature={cfg.feature!r} is not in {cfg.dataset.root}; its images: {src.meta.camera_keys}")
    tolerance = cfg.tolerance if cfg.tolerance is not None else (0.0 if _lossless(src.meta.features[cfg.feature])
                                                                 else 3.0)
    starts, ends = src.meta.episodes["dataset_from_index"], src.meta.episodes["dataset_to_index"]
    spans = [range(int(starts[e]), int(ends[e])) for e in range(src.meta.total_episodes)]
    t0 = time.perf_counter()
    aligner = Aligner(sessions, original, tolerance, cfg.progress)
    candidates = [aligner.candidates(_episode_frames(src, e, span, cfg.feature)) for e, span in enumerate(spans)]
    lengths = [len(span) for span in spans]
    candidates = aligner.refine(candidates, lengths, lambda e, k: _decoded(src[spans[e][k]], cfg.feature))
    placed = aligner.place(candidates, lengths)
    for e, start in enumerate(placed):
        aligner.check_coverage(e, aligner.deliveries[start], target)
    features = {k: dict(v) for k, v in src.meta.features.items() if k not in
                ("timestamp", "frame_index", "episode_index", "index", "task_index")}
    features[cfg.feature] = {**features[cfg.feature], "shape": [target.height, target.width, 3], "info": None}
    for feature in features.values():
        if feature.get("dtype") == "video":
            feature.pop("info", None)
    encoder = RGBEncoderConfig(vcodec=cfg.video.vcodec, crf=cfg.video.crf, pix_fmt=cfg.video.pix_fmt,
                               g=cfg.video.g, preset=cfg.video.preset)
    out = LeRobotDataset.create(cfg.out_repo_id or f"{cfg.dataset.repo_id}_rerendered", src.fps, features,
                                root=cfg.out_root, robot_type=src.meta.robot_type, use_videos=True,
                                rgb_encoder=encoder, streaming_encoding=True,
                                encoder_queue_maxsize=0)  # unbounded: LeRobot drops frames when full
    # episodes are in delivery order, so both renderers stream each session forward once
    old = {k: SessionRenderer(s, original, cache=1) for k, s in enumerate(sessions)}
    new = {k: SessionRenderer(s, target, cache=1) for k, s in enumerate(sessions)}
    report = []
    try:
        for e in tqdm(range(len(spans)), desc=PROG, unit="episode", file=sys.stderr,
                      disable=None if cfg.progress else True):
            match = Match(placed[e])
            for k, i in enumerate(spans[e]):  # one dataset item at a time, not an episode's
                item = src[i]
                d = aligner.deliveries[match.start + k]
                aligner.verify(e, _decoded(item, cfg.feature), old[d.session].image(d.newest), match)
                frame = {name: _value(item[name], src.meta.features[name]) for name in features}
                frame[cfg.feature] = new[d.session].image(d.newest)
                frame["task"] = item["task"]
                out.add_frame(frame)
            out.save_episode()
            report.append({"episode": e, "frames": len(spans[e]), "first_delivery": match.start,
                           "mean_error": match.error, "max_error": match.max_error})
    except BaseException:
        out.finalize()
        shutil.rmtree(cfg.out_root, ignore_errors=True)  # no half-written dataset left behind
        raise
    out.finalize()
    try:
        check_video_frames(cfg.out_root)
    except CliError:
        shutil.rmtree(cfg.out_root, ignore_errors=True)
        raise
    labels = Path(cfg.dataset.root) / EPISODES_FILENAME
    if labels.is_file():
        shutil.copy2(labels, Path(cfg.out_root) / EPISODES_FILENAME)
    return {"episodes": report, "seconds": time.perf_counter() - t0, "tolerance": tolerance,
            "camera": draccus.encode(target)}


def _value(value: Any, feature: dict) -> Any:
    """A dataset item's value as add_frame takes it (images HWC uint8, vectors numpy)."""
    if feature.get("dtype") in ("video", "image"):
        return np.round(value.numpy().transpose(1, 2, 0) * 255).astype(np.uint8)
    return value.numpy() if hasattr(value, "numpy") else value


def main(argv: list[str] | None = None) -> None:
    def body() -> int:
        cfg = parse_config(RerenderConfig, argv)
        result = rerender(cfg)
        worst = max((r["mean_error"] for r in result["episodes"]), default=0.0)
        print(f"{PROG}: {len(result['episodes'])} episodes verified against the raw sidecar (worst frame: mean "
              f"grey error {worst:.3f}, tolerance {result['tolerance']:g}) and re-rendered into {cfg.out_root} "
              f"in {result['seconds']:.0f} s; camera {result['camera']}")
        return 0

    run_tool(PROG, body)
