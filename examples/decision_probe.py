"""Open loop: does a trained policy's planned carry depend on the box's content, and only through touch?

For each dataset episode, the observation `--before` frames before the expert's carry starts (the moment
an ACT policy with n_action_steps 10 commits its carry) goes through the policy as lerobot-eval runs it
(`analysis.predictor`); the printed figure is the planned pan change over the chunk (first to last step,
in the policy's normalised action units; the bins lie at pan -80, -50, +50, +80 deg, so its sign is the
side), per true content, with the tactile image as recorded and blanked (all pixels 0, the `blank`
camera's image). The expert's own pan change over the same frames is the target. A policy that uses touch
plans content-dependent carries that collapse when the tactile image is blanked.
Run: .venv/bin/python examples/decision_probe.py POLICY_DIR DATASET_ROOT [--episodes 40] [--before 5]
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
from spectrobot_lerobot.sim.expert import Plan

TACTILE = "observation.images.tactile"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policy", type=Path, help="a pretrained_model folder")
    ap.add_argument("root", type=Path, help="the spectrobot-sim-dataset (or lerobot-record) dataset root")
    ap.add_argument("--episodes", type=int, default=40)
    ap.add_argument("--before", type=int, default=5, help="frames before the carry starts")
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
    rows = []
    for ep in range(min(args.episodes, len(starts))):
        frame = starts[ep] + int(Plan.draw(args.expert_seed, ep).start("carry") * ds.fps) - args.before
        item = ds[frame]
        obs = {k: item[k].unsqueeze(0) for k in keys} | {"task": [item["task"]]}
        planned = {}
        for condition in ("tactile", "blanked"):
            o = dict(obs)
            if condition == "blanked":
                o[TACTILE] = torch.zeros_like(o[TACTILE])
            chunk = predict(o)[0]
            planned[condition] = float(chunk[-1, 0] - chunk[0, 0])
        expert = float(ds[min(frame + steps - 1, ends[ep] - 1)]["action"][0] - item["action"][0])
        rows.append({"episode": ep, "true": labels[ep].true, **planned, "expert_deg": expert})
    print(f"planned pan change over the {steps}-step chunk, {args.before} frames before the carry "
          f"(normalised units; expert in deg); {args.policy}")
    print(f"{'content':<18} {'n':>3} {'tactile':>16} {'blanked':>16} {'expert':>8}")
    for content in CONTENT_CLASSES:
        r = [x for x in rows if x["true"] == content]
        if not r:
            continue
        t, b = np.array([x["tactile"] for x in r]), np.array([x["blanked"] for x in r])
        e = np.mean([x["expert_deg"] for x in r])
        print(f"{NAMES[content]:<18} {len(r):>3} {t.mean():>+8.3f} ± {t.std():.3f} {b.mean():>+8.3f} ± {b.std():.3f} "
              f"{e:>+7.1f}°")
    side = [np.sign(x["tactile"]) == np.sign(x["expert_deg"]) and abs(x["tactile"]) > 0.1 for x in rows]
    print(f"side planned right (|change| > 0.1 and the expert's sign): {sum(side)}/{len(rows)} with touch, "
          f"{sum(np.sign(x['blanked']) == np.sign(x['expert_deg']) and abs(x['blanked']) > 0.1 for x in rows)}"
          f"/{len(rows)} blanked")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
