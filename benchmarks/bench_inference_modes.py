"""A trained policy's chunk inference on this CPU, run four ways (issue 20, item 7).

`select_action` with the policy's pre- and postprocessor on a freshly reset policy (a whole chunk, as at
every replan), on `--frames` observations of its training dataset, as `bench_realtime.py` times it, each
way in a process of its own (inductor's settings are per process):
- eager: how `lerobot-rollout` runs it by default;
- channels_last: the weights in channels-last memory, which sends PyTorch's batch-1 convolutions to oneDNN
  (no stock setting reaches it; shown for where the eager time goes);
- compile: `--use_torch_compile=true` (inductor, default mode);
- compile_freezing: the same with TORCHINDUCTOR_FREEZING=1 (weights folded as constants, convolutions
  prepacked for oneDNN).
No floor (bench_realtime.py has them). The modes run one after the other: on a VM whose speed drifts, read
them as a comparison within one run.

Run: .venv/bin/python benchmarks/bench_inference_modes.py POLICY_DIR DATASET_ROOT [--frames 60] [--threads N]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
from pathlib import Path

import numpy as np

MODES = ("eager", "channels_last", "compile", "compile_freezing")


def one(mode: str, policy: Path, root: Path, frames: int, threads: int | None) -> None:
    import torch
    import torch._inductor.config as inductor_config
    from bench_realtime import inference_ms

    if threads is not None:
        torch.set_num_threads(threads)
    inductor_config.freezing = mode == "compile_freezing"
    times = inference_ms(policy, root, frames, mode.startswith("compile"), channels_last=mode == "channels_last")
    print(f"{mode:17s} torch threads {torch.get_num_threads()}: median {statistics.median(times):.1f} ms, "
          f"p99 {np.percentile(times, 99):.1f} ms, max {max(times):.1f} ms ({len(times)} observations)", flush=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policy", type=Path, help="a pretrained_model folder")
    ap.add_argument("root", type=Path, help="the dataset the policy was trained on")
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's choice)")
    ap.add_argument("--mode", choices=MODES, default=None, help="run only this one, in this process")
    args = ap.parse_args()
    if args.frames < 1:
        ap.error(f"--frames={args.frames} is invalid: it must be a whole number >= 1")
    if args.mode is not None:
        one(args.mode, args.policy, args.root, args.frames, args.threads)
        return 0
    extra = [] if args.threads is None else [f"--threads={args.threads}"]
    for mode in MODES:
        done = subprocess.run([sys.executable, __file__, str(args.policy), str(args.root), f"--frames={args.frames}",
                               f"--mode={mode}", *extra], capture_output=True, text=True, check=False)
        lines = done.stdout.strip().splitlines()
        print(lines[-1] if done.returncode == 0 and lines else f"{mode:17s} failed ({done.returncode}): "
              f"{(done.stderr.strip().splitlines() or ['?'])[-1]}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
