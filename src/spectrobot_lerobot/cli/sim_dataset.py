"""spectrobot-sim-dataset: a LeRobot dataset of expert shake-sort episodes, made in simulated time.

What `lerobot-record --robot.type=spectrobot_sim_so101 --teleop.type=spectrobot_sim_expert` records, without
waiting for the wall clock: the same features (`observation.state` and `action`: the six `<joint>.pos`,
`observation.images.top`, `observation.images.tactile`), names, shapes and fps, built by LeRobot's own
feature functions from the simulated robot's config, and one episode per box with its label. The frames
are the gym env's (`spectrobot_shake_sort`, the same world and the camera's own FrameMaker): episode k
is the env's episode k (the box's pose and content follow from k and the world seed). Each episode runs
`episode_time_s` like a recording (the box is released about 10-11 s in, then the arm returns home).

Video is lossless by default: H.264 at crf 0 in full-range yuvj444p reproduces grey tactile frames
exactly (and colour frames within one grey level), where LeRobot's default AV1 crf 30 moves tactile grey
levels by up to 95.
"""

from __future__ import annotations

import contextlib
import io
import logging
import multiprocessing
import os
import shutil
import sys
import tempfile
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from ..config import SpectrobotCameraConfig
from ..episodes import EPISODES_FILENAME, write_episode
from ..sim.env import TASK, ShakeSortEnv, sim_camera
from ..sim.expert import expert_action
from ..sim.world import JOINTS
from .common import CliError, check_video_frames, parse_config, run_tool

PROG = "spectrobot-sim-dataset"
TACTILE = "tactile"
log = logging.getLogger(__name__)


@dataclass
class VideoConfig:
    """How every camera's frames are stored (LeRobot applies one encoder to all RGB cameras)."""

    vcodec: str = "h264"  # LeRobot's --dataset.rgb_encoder.vcodec
    crf: int = 0  # 0 with h264: lossless
    pix_fmt: str = "yuvj444p"  # full-range 4:4:4: grey frames exactly, colour within one grey level
    g: int = 2  # keyframe interval, as LeRobot's default
    preset: str = "ultrafast"  # lossless either way; the fastest x264 preset saves a third of the CPU


@dataclass
class SimDatasetConfig:
    root: Path | None = None  # where the dataset is written (must not exist yet)
    repo_id: str = "local/shake_sort"  # the dataset's name, as --dataset.repo_id
    episodes: int = 40  # boxes; every four consecutive ones hold the four contents
    first_episode: int = 0  # the env episode number of the first box
    episode_time_s: float = 13.0  # per episode, as --dataset.episode_time_s
    fps: int = 30  # frames per second of the dataset and the cameras, as --dataset.fps
    world_seed: int = 0  # --robot.seed of the equivalent lerobot-record (box poses, contents)
    expert_seed: int = 0  # --teleop.seed (the demonstrator's timing and style)
    box_spread: float = 1.0  # --robot.box_spread: 1 boxes anywhere in their area, 0 always at its centre
    camera: dict[str, Any] = field(default_factory=dict)  # tactile camera settings, as in --robot.cameras
    top_height: int = 96  # the rendered top camera's height, pixels (the sim robot's top_height)
    top_width: int = 128  # its width, pixels
    task: str = TASK  # the task text stored with every frame, as --dataset.single_task
    labels_path: Path | None = None  # default: <root>/spectrobot_episodes.jsonl
    video: VideoConfig = field(default_factory=VideoConfig)
    jobs: int = 2  # worker processes; each writes a share of the episodes, then they are merged in order
    progress: bool = True  # show progress bars (on a terminal only)

    def __post_init__(self) -> None:
        if self.root is None:
            raise ValueError("root is required: --root=DIR (a folder that does not exist yet)")
        for name, low in (("episodes", 1), ("fps", 1), ("top_height", 1), ("top_width", 1), ("first_episode", 0),
                          ("jobs", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"{name}={value!r} is invalid: it must be a whole number >= {low}")
        if not 0.0 <= self.box_spread <= 1.0:
            raise ValueError(f"box_spread={self.box_spread!r} is invalid: allowed 0 (always the centre) .. 1")
        if not 0 < self.episode_time_s <= 600:
            raise ValueError(f"episode_time_s={self.episode_time_s!r} is invalid: allowed (0, 600] s")
        self.camera_config()  # validates the camera settings now

    def camera_config(self) -> SpectrobotCameraConfig:
        return sim_camera({**self.camera, "fps": self.fps})


def dataset_features(cfg: SimDatasetConfig) -> dict[str, dict]:
    """Exactly the features lerobot-record writes for the simulated robot with this camera."""
    from lerobot.datasets.pipeline_features import aggregate_pipeline_dataset_features, create_initial_features
    from lerobot.processor import make_default_processors
    from lerobot.utils.feature_utils import combine_feature_dicts

    from ..sim.robot import SpectrobotSimSO101, SpectrobotSimSO101Config

    camera = cfg.camera_config()
    robot = SpectrobotSimSO101(SpectrobotSimSO101Config(
        cameras={TACTILE: camera}, seed=cfg.world_seed, sample_rate=camera.sample_rate,
        top_height=cfg.top_height, top_width=cfg.top_width, box_spread=cfg.box_spread))
    teleop_proc, _, obs_proc = make_default_processors()
    return combine_feature_dicts(
        aggregate_pipeline_dataset_features(teleop_proc, create_initial_features(action=robot.action_features),
                                            use_videos=True),
        aggregate_pipeline_dataset_features(obs_proc, create_initial_features(observation=robot.observation_features),
                                            use_videos=True),
    )


def _encoder(cfg: SimDatasetConfig) -> Any:
    from lerobot.configs.video import RGBEncoderConfig

    return RGBEncoderConfig(vcodec=cfg.video.vcodec, crf=cfg.video.crf, pix_fmt=cfg.video.pix_fmt, g=cfg.video.g,
                            preset=cfg.video.preset)


def _bars(cfg: SimDatasetConfig) -> bool:
    """Whether LeRobot's and the datasets library's own progress bars may show: asked for, on a terminal."""
    return cfg.progress and sys.stderr.isatty()


def _write_share(cfg: SimDatasetConfig, root: Path, episodes: range, position: int) -> list[dict[str, Any]]:
    """Write `episodes` (env episode numbers) as one dataset at `root`; returns their labels in order."""
    from lerobot.datasets import LeRobotDataset
    from lerobot.utils.constants import ACTION, OBS_STR
    from lerobot.utils.feature_utils import build_dataset_frame

    logging.getLogger("libav").setLevel(logging.ERROR)
    if not _bars(cfg):  # the datasets library's "Map:" bars, one per saved episode
        import datasets

        datasets.disable_progress_bars()
    features = dataset_features(cfg)
    dataset = LeRobotDataset.create(cfg.repo_id, cfg.fps, features, root=root, robot_type="spectrobot_sim_so101",
                                    use_videos=True, rgb_encoder=_encoder(cfg), streaming_encoding=True,
                                    encoder_queue_maxsize=0)  # unbounded: LeRobot drops frames when full
    tactile = {k: v for k, v in cfg.camera.items() if k != "type"}
    env = ShakeSortEnv(fps=cfg.fps, world_seed=cfg.world_seed, tactile=tactile, top_height=cfg.top_height,
                       top_width=cfg.top_width, box_spread=cfg.box_spread)
    steps = round(cfg.episode_time_s * cfg.fps)
    labels = []
    try:
        for k in tqdm(episodes, desc=f"{PROG} [{position + 1}]", unit="episode", file=sys.stderr, position=position,
                      disable=None if cfg.progress else True):
            obs, _ = env.reset(seed=k)
            for _ in range(steps):
                action = expert_action(env.episode, env.world.time, cfg.expert_seed)
                observation = {f"{j}.pos": float(v) for j, v in zip(JOINTS, env.world.joints(), strict=True)}
                observation["top"], observation[TACTILE] = obs["pixels"]["top"], obs["pixels"]["tactile"]
                commanded = {f"{j}.pos": float(v) for j, v in zip(JOINTS, action, strict=True)}
                dataset.add_frame({**build_dataset_frame(features, observation, prefix=OBS_STR),
                                   **build_dataset_frame(features, commanded, prefix=ACTION), "task": cfg.task})
                obs, *_ = env.step(action)
            dataset.save_episode()
            ep = env.episode
            labels.append({"true": ep.content, "chosen": ep.delivered, "success": ep.success, "steps": steps,
                           "lifted": ep.lifted, "peak_g": ep.peak_g})
    finally:
        dataset.finalize()
        env.close()
    return labels


def write_dataset(cfg: SimDatasetConfig) -> Path:
    """Write the dataset (in `jobs` shares written in parallel, merged in episode order); returns its root."""
    assert cfg.root is not None
    if cfg.root.exists():
        raise CliError(f"root={str(cfg.root)!r} exists already; give a new folder")
    labels_path = cfg.labels_path or cfg.root / EPISODES_FILENAME
    jobs = min(cfg.jobs, cfg.episodes)
    bounds = np.linspace(cfg.first_episode, cfg.first_episode + cfg.episodes, jobs + 1).round().astype(int)
    shares = [range(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
    t0 = time.perf_counter()
    if jobs == 1:
        labels = _write_share(cfg, cfg.root, shares[0], 0)
    else:
        cfg.root.parent.mkdir(parents=True, exist_ok=True)
        work = Path(tempfile.mkdtemp(prefix=".spectrobot-sim-dataset-", dir=cfg.root.parent))
        try:
            roots = [work / f"share-{i}" for i in range(jobs)]
            context = multiprocessing.get_context("spawn")  # no inherited threads or locks from the parent
            with ProcessPoolExecutor(max_workers=jobs, mp_context=context, initializer=_exit_with_parent,
                                     initargs=(os.getpid(),)) as pool:
                results = list(pool.map(_write_share, [cfg] * jobs, roots, shares, range(jobs)))
            labels = [label for share in results for label in share]
            _merge(cfg, roots)
        finally:
            shutil.rmtree(work, ignore_errors=True)
    try:
        check_video_frames(cfg.root)
    except CliError:
        shutil.rmtree(cfg.root, ignore_errors=True)  # never leave a dataset whose images and rows disagree
        raise
    for number, label in enumerate(labels):
        write_episode(labels_path, episode=number, **label)
    wall = time.perf_counter() - t0
    simulated = cfg.episodes * cfg.episode_time_s
    print(f"{PROG}: wrote {cfg.episodes} episodes ({simulated:.0f} s simulated) to {cfg.root} in {wall:.0f} s "
          f"({simulated / wall:.1f}x real time, {jobs} job{'s' if jobs > 1 else ''}); labels in {labels_path}")
    return cfg.root


def _exit_with_parent(parent: int) -> None:
    """A worker whose parent was killed (SIGKILL: no cleanup ran) would wait forever on its own queue's pipe."""

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, name="spectrobot-parent-watch", daemon=True).start()


def _merge(cfg: SimDatasetConfig, roots: list[Path]) -> None:
    """LeRobot's own merge: parquet rows and mp4 streams are concatenated (stream copy, no re-encoding)."""
    from lerobot.datasets import LeRobotDataset
    from lerobot.datasets.dataset_tools import merge_datasets

    shares = [LeRobotDataset(cfg.repo_id, root=root) for root in roots]
    # its tqdm bars take no switch: off a terminal (or with progress=false) they go to a buffer, shown only
    # if the merge fails (logging keeps its own stream)
    quiet = not _bars(cfg)
    bars = io.StringIO()
    try:
        with contextlib.redirect_stderr(bars) if quiet else contextlib.nullcontext():
            merge_datasets(shares, output_repo_id=cfg.repo_id, output_dir=cfg.root)
    except BaseException:
        sys.stderr.write(bars.getvalue())
        raise


def main(argv: list[str] | None = None) -> None:
    def body() -> int:
        write_dataset(parse_config(SimDatasetConfig, argv))
        return 0

    run_tool(PROG, body)
