"""What smaller images would buy the recipe's policy at inference (issue 20, item 7), without training one.

The trained policy's ACT configuration (dim_model, layers, chunk, backbone) with other image sizes, random
weights (the time does not depend on them): the model's forward at batch 1, compiled as
`lerobot-rollout --use_torch_compile=true` runs it with TORCHINDUCTOR_FREEZING=1 (bench_realtime.py),
`--runs` calls after a warm-up, for each `--sizes` entry TACTILExTOP (rows x columns). The first size runs
again last: on a VM whose speed drifts, read the sizes against the two runs of the first. No floor
(bench_realtime.py has them; it times a trained policy with its pre- and postprocessor).

Run: .venv/bin/python benchmarks/bench_image_size.py POLICY_DIR [--sizes 64x224,48x64 64x112,48x64 ...]
     [--runs 150] [--threads N]
"""

from __future__ import annotations

import argparse
import copy
import re
import statistics
import time
from pathlib import Path

import numpy as np
import torch
import torch._inductor.config as inductor_config
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.policies.act.configuration_act import ACTConfig
from lerobot.policies.act.modeling_act import ACT

SIZE = re.compile(r"^(\d+)x(\d+),(\d+)x(\d+)$")


def forward_ms(config: ACTConfig, tactile: tuple[int, int], top: tuple[int, int], runs: int) -> list[float]:
    config = copy.deepcopy(config)
    config.input_features = {"observation.state": PolicyFeature(FeatureType.STATE, (6,)),
                             "observation.images.tactile": PolicyFeature(FeatureType.VISUAL, (3, *tactile)),
                             "observation.images.top": PolicyFeature(FeatureType.VISUAL, (3, *top))}
    torch._dynamo.reset()  # a fresh static compile per size (a changed shape would compile a dynamic one)
    model = torch.compile(ACT(config).eval(), backend="inductor", dynamic=False)
    batch = {"observation.state": torch.randn(1, 6),
             "observation.images": [torch.randn(1, 3, *tactile), torch.randn(1, 3, *top)]}
    times = []
    with torch.inference_mode():
        for n in range(runs + 5):
            start = time.perf_counter()
            model(batch)
            if n >= 5:  # the first calls compile and warm up
                times.append((time.perf_counter() - start) * 1e3)
    return times


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policy", type=Path, help="a pretrained_model folder (its config.json is used)")
    ap.add_argument("--sizes", nargs="+", default=["64x224,48x64", "64x112,48x64", "64x112,32x48", "64x112,24x32"],
                    help="TACTILE_ROWSxCOLUMNS,TOP_HEIGHTxWIDTH per entry")
    ap.add_argument("--runs", type=int, default=150)
    ap.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's choice)")
    args = ap.parse_args()
    sizes = [SIZE.match(s) for s in args.sizes]
    bad = [s for s, m in zip(args.sizes, sizes, strict=True) if m is None or 0 in map(int, m.groups())]
    if bad:
        ap.error(f"--sizes {' '.join(bad)} is invalid: each entry is ROWSxCOLUMNS,HEIGHTxWIDTH, e.g. 64x224,48x64")
    if args.runs < 1:
        ap.error(f"--runs={args.runs} is invalid: it must be a whole number >= 1")
    if not (args.policy / "config.json").is_file():
        ap.error(f"{args.policy} has no config.json: pass a trained policy's pretrained_model folder")
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    inductor_config.freezing = True
    config = ACTConfig.from_pretrained(args.policy)
    for m in [*sizes, sizes[0]]:
        rows, cols, height, width = map(int, m.groups())
        times = forward_ms(config, (rows, cols), (height, width), args.runs)
        print(f"tactile {rows}x{cols}, top {height}x{width}, torch threads {torch.get_num_threads()}: median "
              f"{statistics.median(times):.1f} ms, p90 {np.percentile(times, 90):.1f}, p99 "
              f"{np.percentile(times, 99):.1f} ({len(times)} forwards)", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
