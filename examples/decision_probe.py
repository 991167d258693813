"""Open loop: does a trained policy's planned carry depend on the box's content, and only through touch?

For each dataset episode, the observation `--before` frames before the expert's carry starts (0: its
first frame, where the pan has not moved yet) goes through the policy as lerobot-eval runs it
(`analysis.predictor`). Printed per true content, with the tactile image as recorded and blanked (all
pixels 0, the `blank` camera's image): the planned pan at the chunk's last step inside the carry (its end,
when the chunk reaches that far), in degrees, and the bin whose carry is nearest to it there. Every carry
follows one C2 profile in time, each to its own bin (pan -80, -50, +50, +80 deg), so a bin's pan at that
step is the carry's start plus the same fraction of the way, read from the expert's own action; "none"
when the plan stays nearer the carry's start than any bin (no carry). The learnability ladder's rung (b)
counts the episodes whose planned bin is the content's own, all four bins. A policy that uses touch plans
content-dependent carries that collapse when the tactile image is blanked.
Run: .venv/bin/python examples/decision_probe.py POLICY_DIR DATASET_ROOT [--episodes 40] [--before 0]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch
from lerobot.datasets import LeRobotDataset

from spectrobot_lerobot.analysis.predictor import ChunkPredictor, load_policy
from spectrobot_lerobot.cli.report import NAMES
from spectrobot_lerobot.episodes import CONTENT_CLASSES, read_episodes
from spectrobot_lerobot.sim.expert import CARRY_S, Plan
from spectrobot_lerobot.sim.world import BIN_PAN_DEG

TACTILE = "observation.images.tactile"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policy", type=Path, help="a pretrained_model folder")
    ap.add_argument("root", type=Path, help="the spectrobot-sim-dataset (or lerobot-record) dataset root")
    ap.add_argument("--episodes", type=int, default=40)
    ap.add_argument("--before", type=int, default=0, help="frames before the carry starts")
    ap.add_argument("--expert_seed", type=int, default=0, help="the dataset's --expert_seed / --teleop.seed")
    ap.add_argument("--json", type=Path, default=None, help="also write the per-episode values here")
    args = ap.parse_args()
    ds = LeRobotDataset("local/shake_sort", root=args.root)
    policy, pre, post = load_policy(args.policy, ds.meta, "cpu")
    if TACTILE not in policy.config.input_features:
        raise SystemExit(f"{args.policy}: the policy has no {TACTILE} input")
    predict = ChunkPredictor(policy, pre, post)
    labels = {e.episode: e for e in read_episodes([args.root / "spectrobot_episodes.jsonl"])}
    starts = [int(i) for i in ds.meta.episodes["dataset_from_index"]]
    ends = [int(i) for i in ds.meta.episodes["dataset_to_index"]]
    keys = list(policy.config.input_features)
    steps = int(policy.config.chunk_size)
    at = min(args.before + round(CARRY_S * ds.fps), steps - 1)  # the carry's end, or the chunk's last step
    if at < args.before + 1:
        raise SystemExit(f"--before={args.before}: the policy's chunk ({steps} steps) ends before the carry starts")
    mean, std = (np.asarray(ds.meta.stats["action"][k], dtype=np.float64)[0] for k in ("mean", "std"))
    names, pans = list(BIN_PAN_DEG), np.array(list(BIN_PAN_DEG.values()))
    actions = np.stack(ds.hf_dataset.with_format("numpy")["action"])  # the demonstrator's, without decoding video
    rows = []
    for ep in range(min(args.episodes, len(starts))):
        frame = starts[ep] + int(Plan.draw(args.expert_seed, ep).start("carry") * ds.fps) - args.before
        item = ds[frame]
        start = float(actions[frame + args.before, 0])  # the pan where the carry starts
        expert = float(actions[min(frame + at, ends[ep] - 1), 0])
        way = (expert - start) / (BIN_PAN_DEG[labels[ep].true] - start)  # the fraction of the carry done at `at`
        refs = start + (pans - start) * way  # each bin's pan there
        obs = {k: item[k].unsqueeze(0) for k in keys} | {"task": [item["task"]]}
        planned = {}
        for condition in ("tactile", "blanked"):
            o = dict(obs)
            if condition == "blanked":
                o[TACTILE] = torch.zeros_like(o[TACTILE])
            chunk = predict(o)[0].numpy()  # normalised units: back to degrees with the dataset's stats
            pan = float(chunk[at, 0] * std + mean)
            planned[condition] = pan
            # no carry (the pan stays nearer the carry's start than any bin's) chooses no bin
            near = int(np.argmin(np.abs(refs - pan)))
            planned[f"{condition}_bin"] = names[near] if abs(refs[near] - pan) < abs(pan - start) else None
        rows.append({"episode": ep, "true": labels[ep].true, **planned, "expert_deg": expert})
    print(f"planned pan (deg) at chunk step {at} ({at - args.before} of the carry's {round(CARRY_S * ds.fps)} "
          f"frames), observed {args.before} frames before the carry; "
          f"{args.policy}")
    print(f"{'content':<18} {'n':>3} {'tactile':>14} {'blanked':>14} {'expert':>8}  right bin (touch, blanked)")
    for content in CONTENT_CLASSES:
        r = [x for x in rows if x["true"] == content]
        if not r:
            continue
        t, b = np.array([x["tactile"] for x in r]), np.array([x["blanked"] for x in r])
        e = np.mean([x["expert_deg"] for x in r])
        right = sum(x["tactile_bin"] == content for x in r), sum(x["blanked_bin"] == content for x in r)
        print(f"{NAMES[content]:<18} {len(r):>3} {t.mean():>+7.1f} ± {t.std():4.1f} {b.mean():>+7.1f} ± {b.std():4.1f} "
              f"{e:>+7.1f}   {right[0]}/{len(r)}, {right[1]}/{len(r)}")
    four = sum(x["tactile_bin"] == x["true"] for x in rows), sum(x["blanked_bin"] == x["true"] for x in rows)
    print(f"rung (b), the planned bin is the content's own (all four bins): {four[0]}/{len(rows)} with touch, "
          f"{four[1]}/{len(rows)} blanked (chance {len(rows) / 4:g})")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
