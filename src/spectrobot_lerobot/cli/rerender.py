"""spectrobot-rerender: a recorded LeRobot dataset with its tactile video made again at other camera settings,
from the raw sidecar the camera kept (`raw_dir`) while `lerobot-record` (or `lerobot-rollout`) ran.

The camera cannot see LeRobot's episodes, so the tool finds which delivered frame became which dataset
frame, and verifies it: the frames re-rendered with the recording's own settings must reproduce the
dataset's tactile frames (exactly, or within the video codec's error: `tolerance`), episode by episode; an
episode that does not is refused, by name. Then every frame is rendered with the new settings at exactly
the newest sample its original showed, and a new dataset is written, identical in everything but the
tactile video (states, actions, tasks, timestamps, the other cameras' frames), losslessly by default.

    spectrobot-rerender --dataset.root=data/shake_sort --raw_dir=data/shake_sort_raw \\
        --camera='{n_fft: 64}' --out_root=data/shake_sort_nfft64
"""

from __future__ import annotations

import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import draccus
import numpy as np
from tqdm import tqdm

from ..config import SpectrobotCameraConfig, camera_config
from ..episodes import EPISODES_FILENAME
from ..replay import Delivery, SessionRenderer, deliveries
from ..sidecar import read_sessions
from .common import CliError, check_video_frames, parse_config, run_tool
from .sim_dataset import VideoConfig

PROG = "spectrobot-rerender"
PRESET_FIELDS = ("f_max", "db_min", "db_max", "sensitivity", "unit")


@dataclass
class DatasetRef:
    root: Path | None = None  # the recorded dataset (its --dataset.root)
    repo_id: str = "local/dataset"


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


def _lossless(info: dict) -> bool:
    video = info.get("info", {})
    return video.get("video.crf") == 0 and video.get("video.pix_fmt") in ("yuvj444p", "yuvj420p", "gbrp")


@dataclass
class Match:
    start: int  # index into the deliveries of the episode's first frame
    error: float  # mean grey error of the episode's worst frame against its re-render
    max_error: int


class Aligner:
    """Finds, for each dataset episode in order, the run of consecutive deliveries that made it."""

    def __init__(self, sessions: list, original: SpectrobotCameraConfig, tolerance: float) -> None:
        self.deliveries = deliveries(sessions)
        self.renderers = {k: SessionRenderer(s, original) for k, s in enumerate(sessions)}
        self.tolerance = tolerance
        self.position = 0

    def render(self, d: Delivery) -> np.ndarray:
        return self.renderers[d.session].image(d.newest)

    def _errors(self, d: Delivery, frame: np.ndarray) -> tuple[float, int]:
        diff = np.abs(self.render(d).astype(np.int16) - frame.astype(np.int16))
        return float(diff.mean()), int(diff.max())

    def match(self, episode: int, frames: list[np.ndarray]) -> Match:
        n = len(frames)
        for start in range(self.position, len(self.deliveries) - n + 1):
            run = self.deliveries[start:start + n]
            if len({d.session for d in run}) != 1:
                continue
            if self._errors(run[0], frames[0])[0] > self.tolerance:
                continue
            worst, worst_max, ok = 0.0, 0, True
            for d, frame in zip(run, frames, strict=True):
                err, err_max = self._errors(d, frame)
                if err > self.tolerance:
                    ok = False
                    break
                worst, worst_max = max(worst, err), max(worst_max, err_max)
            if ok:
                self.position = start + n
                return Match(start, worst, worst_max)
        raise CliError(f"episode {episode}: its {n} tactile frames are not reproduced by the raw sidecar (from "
                       f"delivery {self.position} on, tolerance {self.tolerance:g} grey levels); the sidecar is "
                       "not this recording's, or the camera settings in its meta.json differ from the recording's")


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
    src = LeRobotDataset(cfg.dataset.repo_id, root=cfg.dataset.root)
    if cfg.feature not in src.meta.features:
        raise CliError(f"feature={cfg.feature!r} is not in {cfg.dataset.root}; its images: {src.meta.camera_keys}")
    tolerance = cfg.tolerance if cfg.tolerance is not None else (0.0 if _lossless(src.meta.features[cfg.feature])
                                                                 else 3.0)
    aligner = Aligner(sessions, original, tolerance)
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
    new_renderers = {k: SessionRenderer(s, target) for k, s in enumerate(sessions)}
    starts, ends = src.meta.episodes["dataset_from_index"], src.meta.episodes["dataset_to_index"]
    report = []
    t0 = time.perf_counter()
    try:
        for e in tqdm(range(src.meta.total_episodes), desc=PROG, unit="episode", file=sys.stderr,
                      disable=None if cfg.progress else True):
            items = [src[i] for i in range(int(starts[e]), int(ends[e]))]
            match = aligner.match(e, [_decoded(item, cfg.feature) for item in items])
            for k, item in enumerate(items):
                d = aligner.deliveries[match.start + k]
                frame = {name: _value(item[name], src.meta.features[name]) for name in features}
                frame[cfg.feature] = new_renderers[d.session].image(d.newest)
                frame["task"] = item["task"]
                out.add_frame(frame)
            out.save_episode()
            report.append({"episode": e, "frames": len(items), "first_delivery": match.start,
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
