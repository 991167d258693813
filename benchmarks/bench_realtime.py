"""Does a trained policy hold the control rate on the real-time simulated robot? (issue 20, item 7)

1. Chunk inference: the policy's preprocessor, `select_action` on a freshly reset policy (so it computes a
   whole chunk, as on every replan) and its postprocessor, timed on `--frames` observations of the
   training dataset. Floor: median and p99 under one tick (1/fps).
2. The control loop: `lerobot-rollout` of the policy on `spectrobot_sim_so101` for `--episodes` episodes
   of `--episode_s`. Each control step records one frame, so the achieved rate is the episode's length in
   the dataset lerobot-rollout writes, over `--episode_s`. Floor: >= 99 % of fps in every episode.
   The rollout runs through benchmarks/timed_rollout.py (the console script's main(), each chunk an ACT
   policy computes timed in that process): chunk inference where it runs, beside the cameras and the
   simulated world on the same cores, the first chunk (compile, warm-up) left out. Floor: as in 1.

Run: .venv/bin/python benchmarks/bench_realtime.py POLICY_DIR DATASET_ROOT --work outputs/rt
     [--tactile "{height: 64, n_fft: 512}"] [--top 48x64] [--episodes 2] [--episode_s 12] [--threads N] [--compile]
     [--rollout_arg=--dataset.num_image_writer_processes=1 ...]
--threads sets torch's (and OpenMP's) threads in both parts; default: torch's own choice (the cores).
--compile times what `lerobot-rollout --use_torch_compile=true` runs: `predict_action_chunk` through
torch.compile (inductor), with TORCHINDUCTOR_FREEZING=1 (weights frozen and prepacked for oneDNN: at batch 1
PyTorch's eager CPU path runs the small 3x3 convolutions through its slower im2col kernel). LeRobot 0.6.1's
synchronous engine compiles in the first policy tick of the first episode (20-60 s here), so the rollout
then plays one warm-up episode more, reported and left out of the floor, as a user would run one.
Exits 1 when a floor is not met. Run it on a quiet machine: it measures this CPU, not the code.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch
import torch._inductor.config as inductor_config
from lerobot.datasets import LeRobotDataset, LeRobotDatasetMetadata

from spectrobot_lerobot.analysis.predictor import load_policy

RATE_FLOOR = 0.99


def inference_ms(policy_dir: Path, root: Path, frames: int, compile_: bool, channels_last: bool = False) -> list[float]:
    ds = LeRobotDataset("local/realtime", root=root)
    policy, pre, post = load_policy(policy_dir, ds.meta, "cpu")
    if channels_last:  # the weights only: no stock setting reaches it (benchmarks/bench_inference_modes.py)
        policy = policy.to(memory_format=torch.channels_last)
    if compile_:  # as lerobot-rollout's --use_torch_compile=true wraps it
        policy.predict_action_chunk = torch.compile(policy.predict_action_chunk, backend="inductor", mode="default")
    keys = list(policy.config.input_features)
    picks = np.linspace(0, len(ds) - 1, frames + 5).astype(int)
    times = []
    with torch.inference_mode():
        for n, index in enumerate(picks):
            item = ds[int(index)]
            obs = {k: item[k].unsqueeze(0) for k in keys} | {"task": [item["task"]]}
            policy.reset()
            start = time.perf_counter()
            post(policy.select_action(pre(dict(obs))))
            if n >= 5:  # the first calls warm up the allocator and the kernels (and compile)
                times.append((time.perf_counter() - start) * 1e3)
    return times


def rollout_rates(policy_dir: Path, work: Path, tactile: str, top: tuple[int, int], episodes: int,
                  episode_s: float, fps: int, threads: int | None, compile_: bool, extra: list[str]
                  ) -> tuple[list[float], list[float]]:
    """Each episode's achieved rate (Hz), and the time (ms) of each chunk the policy computed in the rollout."""
    labels, chunk_times = work / "rollout" / "spectrobot_episodes.jsonl", work / "chunk_times.txt"
    for old in (work / "rollout", work / "rollout_dataset"):
        shutil.rmtree(old, ignore_errors=True)
    chunk_times.unlink(missing_ok=True)
    command = [
        sys.executable, str(Path(__file__).with_name("timed_rollout.py")), str(chunk_times), "--strategy.type=episodic",
        "--robot.type=spectrobot_sim_so101",
        f"--robot.cameras={{tactile: {{type: spectrobot, source: {{type: sim_world}}, {tactile.strip('{} ')}}}}}",
        "--robot.box_spread=0", f"--robot.top_height={top[0]}", f"--robot.top_width={top[1]}",
        f"--robot.labels_path={labels}", f"--policy.path={policy_dir}", "--policy.device=cpu",
        "--dataset.repo_id=local/rollout_realtime", f"--dataset.root={work / 'rollout_dataset'}",
        "--dataset.push_to_hub=false", "--dataset.single_task=Pick up the box, shake it, and put it in the bin",
        f"--dataset.num_episodes={episodes}", f"--dataset.episode_time_s={episode_s}", "--dataset.reset_time_s=0",
        f"--dataset.fps={fps}", "--play_sounds=false", f"--use_torch_compile={str(compile_).lower()}", *extra,
    ]
    env = os.environ | {"HF_HUB_OFFLINE": "1", "HF_HOME": str(work / "hf")}
    if threads is not None:
        env |= {"OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads)}
    log = work / "rollout.log"
    with log.open("w") as out:
        code = subprocess.run(command, env=env, stdout=out, stderr=subprocess.STDOUT, check=False).returncode
    if code != 0:
        raise SystemExit(f"lerobot-rollout failed (exit {code}); its output: {log}")
    lengths = LeRobotDatasetMetadata("local/rollout_realtime", root=work / "rollout_dataset").episodes["length"]
    return [int(n) / episode_s for n in lengths], [float(t) for t in chunk_times.read_text().split()]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policy", type=Path, help="a pretrained_model folder")
    ap.add_argument("root", type=Path, help="the dataset the policy was trained on (for its features)")
    ap.add_argument("--work", type=Path, default=Path("outputs/realtime"))
    ap.add_argument("--tactile", default=None, help="the camera settings it was trained with (default: "
                    "the policy's image size, n_fft 512: {height: H, width: W, n_fft: 512})")
    ap.add_argument("--top", default=None, help="top camera HEIGHTxWIDTH it was trained with (default: the policy's)")
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--episodes", type=int, default=2)
    ap.add_argument("--episode_s", type=float, default=12.0)
    ap.add_argument("--fps", type=int, default=30)
    ap.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's choice)")
    ap.add_argument("--compile", action="store_true", help="torch.compile, as --use_torch_compile=true runs it")
    ap.add_argument("--rollout_arg", action="append", default=[], metavar="ARG",
                    help="one more lerobot-rollout argument (repeatable; later ones win)")
    args = ap.parse_args()
    for name in ("frames", "episodes", "fps"):
        if getattr(args, name) < 1:
            ap.error(f"--{name}={getattr(args, name)} is invalid: it must be a whole number >= 1")
    if not 0 < args.episode_s < math.inf:
        ap.error(f"--episode_s={args.episode_s} is invalid: it must be a finite number of seconds > 0")
    if args.top is not None and not re.fullmatch(r"[1-9]\d*x[1-9]\d*", args.top.lower()):
        ap.error(f"--top={args.top!r} is invalid: allowed HEIGHTxWIDTH in pixels, e.g. 48x64")
    if args.compile:  # the lerobot-rollout it starts reads the variable; this process has imported inductor
        os.environ["TORCHINDUCTOR_FREEZING"] = "1"
        inductor_config.freezing = True
    if args.threads is not None:
        if args.threads < 1:
            ap.error(f"--threads={args.threads} is invalid: it must be a whole number >= 1")
        torch.set_num_threads(args.threads)
    if not (args.policy / "config.json").is_file():
        ap.error(f"{args.policy} is no pretrained_model folder (no config.json), e.g. "
                 "outputs/cpu_recipe/train/checkpoints/last/pretrained_model")
    shapes = {k.rsplit(".", 1)[-1]: v["shape"] for k, v in
              json.loads((args.policy / "config.json").read_text())["input_features"].items()}
    if args.tactile is None:
        if "tactile" not in shapes:
            ap.error(f"{args.policy} has no observation.images.tactile input; give --tactile")
        args.tactile = f"{{height: {shapes['tactile'][1]}, width: {shapes['tactile'][2]}, n_fft: 512}}"
    top = tuple(int(v) for v in args.top.lower().split("x")) if args.top else tuple(shapes.get("top", [3, 48, 64])[1:])
    args.work.mkdir(parents=True, exist_ok=True)
    tick_ms = 1e3 / args.fps
    failures = []

    times = inference_ms(args.policy, args.root, args.frames, args.compile)
    median, p99 = statistics.median(times), float(np.percentile(times, 99))
    print(f"chunk inference, {len(times)} observations, torch threads {torch.get_num_threads()}: "
          f"median {median:.1f} ms, p99 {p99:.1f} ms, max {max(times):.1f} ms (one tick: {tick_ms:.1f} ms)")
    if not (median < tick_ms and p99 < tick_ms):
        failures.append("chunk inference is not under one tick")

    warmup = 1 if args.compile else 0
    rates, chunks = rollout_rates(args.policy, args.work, args.tactile, top, args.episodes + warmup, args.episode_s,
                                  args.fps, args.threads, args.compile, args.rollout_arg)
    chunks = chunks[1:]  # the first compiles (--compile) or warms up the allocator and the kernels
    if chunks:
        median, p99 = statistics.median(chunks), float(np.percentile(chunks, 99))
        print(f"chunk inference inside lerobot-rollout, {len(chunks)} chunks (the first left out): median "
              f"{median:.1f} ms, p99 {p99:.1f} ms, max {max(chunks):.1f} ms (without the pre- and postprocessor)")
    else:
        print("chunk inference inside lerobot-rollout: no chunk timed (benchmarks/timed_rollout.py times ACT only)")
    if not (chunks and median < tick_ms and p99 < tick_ms):
        failures.append("chunk inference inside lerobot-rollout is not under one tick")
    if warmup and rates:
        print(f"lerobot-rollout, warm-up episode (torch.compile in its first policy tick): "
              f"{rates[0]:.2f} Hz, left out")
        rates = rates[warmup:]
    shown = ", ".join(f"{r:.2f} Hz ({r / args.fps:.1%})" for r in rates)
    print(f"lerobot-rollout, {len(rates)} episodes of {args.episode_s:g} s at {args.fps} fps: achieved {shown}")
    if len(rates) != args.episodes or min(rates, default=0.0) < RATE_FLOOR * args.fps:
        failures.append(f"the control rate is not >= {RATE_FLOOR:.0%} of fps in every episode")
    for failure in failures:
        print(f"FLOOR NOT MET: {failure}", file=sys.stderr)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
