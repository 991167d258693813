"""spectrobot-saliency: which frequencies a trained policy uses. Occlusion sensitivity of the predicted
action chunk to bands and time-frequency patches of the tactile image, and (ACT) the attention of the
action queries onto the tactile image's tokens, averaged over time, per episode and per box class.

    spectrobot-saliency --policy.path=outputs/train/checkpoints/last/pretrained_model \\
        --dataset.root=outputs/dataset --camera='{height: 112}' --out=outputs/saliency

The policy runs as lerobot-eval runs it (its own pre- and postprocessor, analysis/predictor.py) on the
dataset's frames; distances are L2 over the whole chunk in the policy's normalised action units. The
dataset does not store the tactile camera's settings, which the frequency axis needs: give them as
`--camera` (a camera mapping, as in --robot.cameras); the default is the simulated reference condition
(20 kS/s, n_FFT 512, 0-10 kHz, 224 x 224). Classes and success come from the dataset's
spectrobot_episodes.jsonl (the data spectrobot-report reads; `--labels` to use another).
"""

from __future__ import annotations

import json
import logging
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..config import SpectrobotCameraConfig, camera_config
from ..episodes import CONTENT_CLASSES, EPISODES_FILENAME, EpisodeLabel, read_episodes
from .common import CliError, DatasetRef, parse_config, run_tool

PROG = "spectrobot-saliency"
OCCLUDERS = ("blank", "mean")


@dataclass
class PolicyArgs:
    path: Path | None = None  # a `pretrained_model` folder, as lerobot-eval's --policy.path
    device: str = "cpu"  # where the policy runs (lerobot-eval's --policy.device)


@dataclass
class SaliencyConfig:
    policy: PolicyArgs = field(default_factory=PolicyArgs)
    dataset: DatasetRef = field(default_factory=DatasetRef)
    out: Path | None = None  # folder for saliency.json and the figures
    episodes: list[int] | None = None  # dataset episode numbers; default: all
    labels: Path | None = None  # episode labels (class, success); default: <dataset.root>/spectrobot_episodes.jsonl
    # the tactile camera's settings when the dataset was recorded (datasets do not store them); default: the
    # simulated reference condition, 20 kS/s, n_fft 512, 0-10 kHz, 224 x 224
    camera: dict[str, Any] = field(default_factory=dict)
    image_key: str = "observation.images.tactile"  # the occluded image (the policy's input of that name)
    band_hz: float = 500.0  # width of the occluded frequency bands
    # blank: the camera's blank level (grey 0 = at or below db_min); mean: the mean image of the analysed frames
    occluder: str = "blank"
    frame_stride: int = 15  # analyse every n-th frame of each episode (15 = 0.5 s at 30 fps)
    patch_columns: int = 16  # image columns per time-frequency patch of the maps
    map_time_s: float = 6.0  # episode time of the mapped frame (the sim's shake ends about 5.7 s in)
    maps_per_class: int = 1  # time-frequency maps per box class (its first successful episodes, else its first)
    batch_size: int = 32  # observations per policy call
    seed: int = 0  # the fixed noise of sampling policies
    progress: bool = True  # a progress bar on stderr (where it is a terminal)

    def __post_init__(self) -> None:
        problems = []
        for name, value, low in (("frame_stride", self.frame_stride, 1), ("patch_columns", self.patch_columns, 1),
                                 ("maps_per_class", self.maps_per_class, 0), ("batch_size", self.batch_size, 2)):
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                problems.append(f"{name}={value!r} is invalid: it must be a whole number >= {low}")
        if not (isinstance(self.band_hz, int | float) and math.isfinite(self.band_hz) and self.band_hz > 0):
            problems.append(f"band_hz={self.band_hz!r} is invalid: it must be a number of Hz > 0")
        if not (isinstance(self.map_time_s, int | float) and math.isfinite(self.map_time_s) and self.map_time_s >= 0):
            problems.append(f"map_time_s={self.map_time_s!r} is invalid: it must be a number of seconds >= 0")
        if self.occluder not in OCCLUDERS:
            problems.append(f"occluder={self.occluder!r} is invalid: allowed {list(OCCLUDERS)}")
        if self.policy.path is None:
            problems.append("policy.path is required: --policy.path=CHECKPOINT/pretrained_model")
        if self.dataset.root is None:
            problems.append("dataset.root is required: --dataset.root=DIR")
        if self.out is None:
            problems.append("out is required: --out=DIR")
        if self.episodes is not None and (not isinstance(self.episodes, list) or not self.episodes or any(
                isinstance(e, bool) or not isinstance(e, int) or e < 0 for e in self.episodes)
                or len(set(self.episodes)) != len(self.episodes)):
            problems.append(f"episodes={self.episodes!r} is invalid: give one or more different episode numbers "
                            ">= 0, e.g. [0,1,2], or leave it out for all")
        if problems:
            raise ValueError("; ".join(problems))
        self.camera_config()

    def camera_config(self) -> SpectrobotCameraConfig:
        return camera_config(self.camera)


# ---- inputs --------------------------------------------------------------------------------------
def episode_labels(cfg: SaliencyConfig, episodes: list[int]) -> tuple[dict[int, EpisodeLabel], Path]:
    """The label of each analysed episode, from the labels file spectrobot-report reads."""
    path = cfg.labels or cfg.dataset.root / EPISODES_FILENAME
    try:
        labels = read_episodes([path])
    except (FileNotFoundError, ValueError) as exc:  # read_episodes names the file (a non-UTF-8 one too)
        raise CliError(f"labels: {exc} (the episode labels give each episode's class and success; "
                       "--labels=FILE)") from None
    by_episode: dict[int, EpisodeLabel] = {}
    for label in labels:
        if label.episode in by_episode:
            raise CliError(f"labels {path}: episode {label.episode} appears twice; give one condition's labels")
        by_episode[label.episode] = label
    missing = [e for e in episodes if e not in by_episode]
    if missing:
        raise CliError(f"labels {path}: no label for episode(s) {missing}")
    return by_episode, Path(path)


def draccus_errors() -> type[BaseException]:
    import draccus

    return draccus.utils.ParsingError


def check_policy_folder(path: Path) -> None:
    """A trained policy's folder: a config.json that is a JSON object with a policy type, and the trained
    weights (without them LeRobot would build a fresh policy, downloading its backbone's weights)."""
    if not (path / "config.json").is_file():
        raise CliError(f"policy.path={str(path)!r} is not a pretrained_model folder (no config.json)")
    try:
        config = json.loads((path / "config.json").read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CliError(f"policy.path={str(path)!r}: config.json is not JSON ({exc})") from None
    if not isinstance(config, dict) or not isinstance(config.get("type"), str):
        raise CliError(f"policy.path={str(path)!r}: config.json names no policy type (a LeRobot policy config "
                       "has \"type\": \"act\", ...)")
    if not (path / "model.safetensors").is_file():
        raise CliError(f"policy.path={str(path)!r} holds no trained weights (model.safetensors): give a checkpoint's "
                       "pretrained_model folder, as lerobot-train writes it")


def check_inputs(cfg: SaliencyConfig, meta: Any, policy: Any, settings: Any) -> None:
    features = list(policy.config.input_features)
    if cfg.image_key not in policy.config.image_features:
        raise CliError(f"image_key={cfg.image_key!r} is not an image input of the policy; its inputs: {features}")
    missing = [k for k in features if k not in meta.features]
    if missing:
        raise CliError(f"the dataset {cfg.dataset.root} lacks the policy's inputs {missing}")
    stored_features = json.loads((cfg.policy.path / "config.json").read_text(encoding="utf-8")).get(
        "input_features") or {}  # as trained: what the policy's config.json says, not the dataset's
    for key in policy.config.image_features:  # a policy trained on other images would run, and mean nothing
        trained = tuple((stored_features.get(key) or {}).get("shape") or policy.config.input_features[key].shape)
        names = meta.features[key].get("names") or []
        shape = tuple(meta.features[key]["shape"])
        stored = (shape[2], shape[0], shape[1]) if len(shape) == 3 and names[:1] != ["channels"] else shape
        if trained != stored:
            raise CliError(f"the policy was trained on {key} images of {' x '.join(map(str, trained))} "
                           f"(channels x rows x columns) but the dataset {cfg.dataset.root} holds "
                           f"{' x '.join(map(str, stored))}: give the dataset it was trained on")
    h, w = meta.features[cfg.image_key]["shape"][:2]
    if (h, w) != (settings.height, settings.width):
        raise CliError(f"the dataset's {cfg.image_key} is {h} rows x {w} columns but --camera gives "
                       f"{settings.height} x {settings.width}: give the camera settings the dataset was recorded "
                       f"with, e.g. --camera='{{height: {h}, width: {w}}}'")


def frame_plan(cfg: SaliencyConfig, meta: Any, episodes: list[int], labels: dict[int, EpisodeLabel]
               ) -> tuple[dict[int, list[int]], dict[int, int]]:
    """(analysed frames per episode, mapped frame per map episode)."""
    lengths = {e: int(meta.episodes["length"][e]) for e in episodes}
    frames = {e: list(range(0, lengths[e], cfg.frame_stride)) for e in episodes}
    maps: dict[int, int] = {}
    for c in CONTENT_CLASSES:
        mine = [e for e in episodes if labels[e].true == c]
        chosen = ([e for e in mine if labels[e].success] + [e for e in mine if not labels[e].success])
        for e in chosen[:cfg.maps_per_class]:
            maps[e] = min(round(cfg.map_time_s * meta.fps), lengths[e] - 1)
    return frames, maps


# ---- the analysis ----------------------------------------------------------------------------------
class Frames:
    """The dataset's frames as lerobot-eval's preprocess_observation hands them to the preprocessor: one
    observation (batch of 1) of the policy's inputs, with the observation history the policy asks for."""

    def __init__(self, cfg: SaliencyConfig, policy: Any, probe: Any) -> None:
        from lerobot.datasets import LeRobotDataset

        self.keys = list(policy.config.input_features)
        deltas = policy.config.observation_delta_indices
        self.ds = probe if deltas is None else LeRobotDataset(
            cfg.dataset.repo_id, root=cfg.dataset.root,
            delta_timestamps={k: [i / probe.fps for i in deltas] for k in self.keys})
        self.start = [int(i) for i in self.ds.meta.episodes["dataset_from_index"]]

    def __call__(self, episode: int, frame: int) -> dict[str, Any]:
        item = self.ds[self.start[episode] + frame]
        obs = {k: item[k].unsqueeze(0) for k in self.keys}
        obs["task"] = [item["task"]]
        return obs


def occluder_image(cfg: SaliencyConfig, frames: Frames, todo: list[tuple[int, int]], shape: tuple[int, int, int],
                   progress: Any) -> tuple[Any, str]:
    """(fill image (C, H, W) in [0, 1], its description)."""
    import torch

    if cfg.occluder == "blank":
        level = cfg.camera_config().blank_level
        return (torch.full(shape, level / 255.0),
                f"blank: grey level {level} (the camera's blank image; 0 = at or below db_min) over all channels")
    total = torch.zeros(shape, dtype=torch.float64)
    for e, f in progress(todo, desc=f"{PROG}: mean image"):
        image = frames(e, f)[cfg.image_key][0]
        total += (image[-1] if image.ndim == 4 else image).double()
    return (total / len(todo)).float(), f"mean: the per-pixel mean image of the {len(todo)} analysed frames"


def run(cfg: SaliencyConfig) -> dict[str, Any]:
    import torch
    from lerobot.datasets import LeRobotDataset
    from tqdm import tqdm

    from ..analysis import bands as axes
    from ..analysis.analyser import Analyser
    from ..analysis.attention import ACTAttention, AttentionUnavailable, rows_profile, token_rows
    from ..analysis.predictor import ChunkPredictor, load_policy
    from ..analysis.summary import class_summaries
    from .report import build_report

    def progress(items: Any = None, **kw: Any) -> Any:
        return tqdm(items, file=sys.stderr, disable=None if cfg.progress else True, **kw)

    t_start = time.perf_counter()
    settings = cfg.camera_config().spectrogram_settings()
    try:
        bands = axes.frequency_bands(settings, cfg.band_hz)
        groups = axes.column_groups(settings.width, cfg.patch_columns)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    root = cfg.dataset.root
    if not (root / "meta" / "info.json").is_file():
        raise CliError(f"dataset.root={str(root)!r} is not a LeRobot dataset (no meta/info.json)")
    check_policy_folder(cfg.policy.path)
    probe = LeRobotDataset(cfg.dataset.repo_id, root=root)
    try:
        policy, pre, post = load_policy(cfg.policy.path, probe.meta, cfg.policy.device)
    except (ValueError, TypeError, KeyError, AttributeError, draccus_errors()) as exc:
        raise CliError(f"policy.path={str(cfg.policy.path)!r}: LeRobot cannot load this policy: "
                       f"{' '.join(str(exc).split()) or type(exc).__name__}") from None
    check_inputs(cfg, probe.meta, policy, settings)
    frames = Frames(cfg, policy, probe)
    meta, fps = frames.ds.meta, frames.ds.fps
    episodes = list(range(meta.total_episodes)) if cfg.episodes is None else list(cfg.episodes)
    if bad := [e for e in episodes if e >= meta.total_episodes]:
        raise CliError(f"episodes={bad} are invalid: the dataset has episodes 0..{meta.total_episodes - 1}")
    labels, labels_path = episode_labels(cfg, episodes)
    plan, maps = frame_plan(cfg, meta, episodes, labels)
    h = settings.height
    todo = [(e, f) for e in episodes for f in sorted(set(plan[e]) | ({maps[e]} if e in maps else set()))]
    fill, occluder = occluder_image(cfg, frames, todo, (3, h, settings.width), progress)
    try:
        attention: ACTAttention | None = ACTAttention(policy, cfg.image_key)
        attention_note = ("ACT decoder's last cross-attention layer: mean over the action queries of the softmax "
                          "weights on the tactile tokens, averaged over heads")
    except AttentionUnavailable as exc:
        attention, attention_note = None, str(exc)
    predictor = ChunkPredictor(policy, pre, post, seed=cfg.seed)
    analyser = Analyser(predictor, attention, cfg.image_key, bands, groups, fill, cfg.batch_size)
    records, map_records = [], []
    spans: list[tuple[int, int]] | None = None
    bar = progress(total=sum(len(v) for v in plan.values()) + len(maps), desc=PROG, unit="frame")
    t_work = time.perf_counter()
    with analyser:
        for e in episodes:
            results = []
            for f in plan[e]:
                results.append(analyser.profile(frames(e, f)))
                bar.update()
            sens = np.asarray([r.sensitivity for r in results])
            record: dict[str, Any] = {
                "episode": e, "class": labels[e].true, "chosen": labels[e].chosen, "success": labels[e].success,
                "frames": plan[e], "time_s": [f / fps for f in plan[e]], "sensitivity": sens.tolist(),
                "profile": sens.mean(axis=0).tolist()}
            if attention is not None:
                tokens = np.asarray([r.attention.sum(axis=-1) for r in results])  # mass per feature-map row
                spans = token_rows(h, tokens.shape[1])
                per_row = rows_profile(tokens.mean(axis=0)[:, None], h)
                record["attention"] = {"tokens": tokens.tolist(), "profile": tokens.mean(axis=0).tolist(),
                                       "share": tokens.sum(axis=1).tolist(), "share_mean": float(tokens.sum(1).mean()),
                                       "rows": per_row.tolist(), "bands": [float(per_row[b.rows].sum()) for b in bands]}
            records.append(record)
            if e in maps:
                obs = frames(e, maps[e])
                result = analyser.map(obs)
                edges = [float(axes.column_edge_s(settings, g.start)) for g in groups]
                map_records.append({
                    "episode": e, "class": labels[e].true, "success": labels[e].success, "frame": maps[e],
                    "time_s": maps[e] / fps, "occluder": cfg.occluder,
                    "time_edges_s": [*edges, float(axes.column_edge_s(settings, groups[-1].stop))],
                    "columns": [[g.start, g.stop] for g in groups], "sensitivity": result.sensitivity.tolist(),
                    "attention": None if result.attention is None else result.attention.tolist(),
                    "attention_time_edges_s": None if result.attention is None else [
                        float(axes.column_edge_s(settings, c)) for c in
                        [0, *(b for _, b in token_rows(settings.width, result.attention.shape[1]))]],
                    "image": _grey(obs[cfg.image_key][0])})
                bar.update()
    bar.close()
    work_s = time.perf_counter() - t_work
    token_hz = None if spans is None else [[float(axes.row_to_frequency(settings, b)),
                                            float(axes.row_to_frequency(settings, a))] for a, b in spans]
    return {
        "tool": PROG,
        "policy": {"path": str(cfg.policy.path), "type": policy.name, "device": cfg.policy.device,
                   "chunk_shape": list(analyser.chunk_shape)},
        "dataset": {"root": str(root), "repo_id": cfg.dataset.repo_id, "fps": fps, "image_key": cfg.image_key,
                    "episodes": episodes},
        "labels": {"file": str(labels_path), "report": build_report([str(labels_path)])["conditions"]},
        "camera": {"settings": {k: getattr(settings, k) for k in ("sample_rate", "n_fft", "f_min", "width",
                                                                     "height", "db_min", "db_max")},
                   "f_max": settings.band_max, "row_spacing_hz": axes.row_spacing_hz(settings),
                   "given": cfg.camera or "default: the simulated reference condition",
                   "row_edges_hz": axes.row_to_frequency(settings, np.arange(h + 1)).tolist(),
                   "image_time_edges_s": [float(axes.column_edge_s(settings, 0)), 0.0]},
        "method": {
            "distance": "L2 norm of (occluded chunk - unoccluded chunk) over all steps and joints",
            "normalisation": predictor.normalisation, "sampling": predictor.sampling,
            "occluder": occluder, "band_hz": cfg.band_hz, "patch_columns": cfg.patch_columns,
            "frame_stride": cfg.frame_stride, "map_time_s": cfg.map_time_s,
            "time_average": "band occlusions span every column (the image's whole time span); episode profiles "
                            "average the analysed frames; class profiles average the successful episodes' "
                            "profiles (spread: sample standard deviation between episodes)",
            "noise_floor": analyser.noise_floor, "determinism": analyser.determinism},
        "bands": [b.to_json() for b in bands],
        "attention": {"available": attention is not None, "method" if attention is not None else "reason":
                      attention_note, "token_rows": spans, "token_hz": token_hz},
        "episodes": records, "classes": class_summaries(records, attention is not None), "maps": map_records,
        "timing": {"total_s": time.perf_counter() - t_start, "analysis_s": work_s, "frames": len(todo),
                   "policy_calls": analyser.calls, "observations": analyser.observations,
                   "ms_per_observation": 1000 * work_s / max(analyser.observations, 1),
                   "torch_threads": torch.get_num_threads(), "device": cfg.policy.device},
    }


def _grey(image: Any) -> list[list[int]]:
    """The current tactile image's first channel as grey levels (for the map figure)."""
    current = image[-1] if image.ndim == 4 else image
    return np.rint(current[0].numpy() * 255).astype(int).tolist()


# ---- outputs --------------------------------------------------------------------------------------
def write_outputs(result: dict[str, Any], out: Path) -> list[Path]:
    from ..analysis import plots

    out.mkdir(parents=True, exist_ok=True)
    written = []
    bands = result["bands"]
    for m in result["maps"]:
        path = out / f"map_episode{m['episode']:03d}_frame{m['frame']:04d}.png"
        plots.save_map(path, m, bands, np.asarray(m["image"], dtype=np.uint8), result["attention"]["token_rows"],
                       result["camera"])
        written.append(path)
    path = out / "episode_profiles.png"
    plots.save_episode_profiles(path, result["episodes"], bands)
    written.append(path)
    path = out / "class_profiles.png"
    plots.save_class_profiles(path, result["classes"], bands, result["attention"]["token_hz"])
    written.append(path)
    path = out / "class_timelines.png"
    plots.save_timelines(path, result["classes"], bands, result["dataset"]["fps"])
    if path.exists():
        written.append(path)
    from ..analysis.summary import markdown

    path = out / "summary.md"
    path.write_text(markdown(result))
    written.append(path)
    path = out / "saliency.json"
    stored = {**result, "maps": [{k: v for k, v in m.items() if k != "image"} for m in result["maps"]]}
    path.write_text(json.dumps(stored, indent=1) + "\n")
    written.insert(0, path)
    return written


def format_summary(result: dict[str, Any]) -> str:
    bands = result["bands"]
    lines = [f"{PROG}: {result['policy']['type']} policy, {len(result['episodes'])} episodes, "
             f"{len(bands)} bands of {result['method']['band_hz']:g} Hz, occluder {result['method']['occluder']}"]
    for c, entry in result["classes"].items():
        s = entry["sensitivity"]
        if not s["n"]:
            lines.append(f"  {c:>10}: no successful episode")
            continue
        k = int(np.argmax(s["mean"]))
        line = (f"  {c:>10}: n={s['n']:3d}  sensitivity peak {bands[k]['f_lo']:.0f}-{bands[k]['f_hi']:.0f} Hz "
                f"({s['mean'][k]:.3g} +- {s['std'][k]:.2g})")
        if "attention" in entry:
            a = entry["attention"]
            j = int(np.argmax(a["mean"]))
            lo, hi = result["attention"]["token_hz"][j]
            line += f"; attention peak {lo:.0f}-{hi:.0f} Hz ({a['mean'][j]:.3g} of the queries' attention)"
        lines.append(line)
    if not result["attention"]["available"]:
        lines.append(f"  attention: not available: {result['attention']['reason']}")
    t = result["timing"]
    lines.append(f"  {t['frames']} frames, {t['observations']} observations in {t['analysis_s']:.1f} s "
                 f"({t['ms_per_observation']:.1f} ms each on {t['device']}, {t['torch_threads']} threads); "
                 f"noise floor {result['method']['noise_floor']:.2g}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    def body() -> int:
        cfg = parse_config(SaliencyConfig, argv)
        logging.getLogger("libav").setLevel(logging.ERROR)
        result = run(cfg)
        written = write_outputs(result, cfg.out)
        print(format_summary(result))
        print(f"wrote {', '.join(str(p) for p in written)}")
        return 0

    run_tool(PROG, body)


if __name__ == "__main__":
    main()
