"""Open loop: does a trained policy plan the demonstrator's shake? The cheap check before rung (a).

For each dataset episode, the recorded observation in the middle of the lift and in the middle of the
shake goes through the policy as lerobot-eval runs it (`analysis.predictor`). Printed per moment: over
the chunk's first `--steps` actions, the elbow's standard deviation in the policy's plan and in the
demonstrator's actions (a shake moves the elbow by ~12 deg; a flat plan by < 1), their correlation, and
the mean absolute error per joint (deg). A policy that will shake in closed loop plans the shake here
first; it costs seconds per checkpoint, where a closed-loop eval costs minutes.
Run: .venv/bin/python examples/motion_probe.py POLICY_DIR DATASET_ROOT [--episodes 3] [--steps 40]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from lerobot.datasets import LeRobotDataset

from spectrobot_lerobot.analysis.predictor import ChunkPredictor, load_policy
from spectrobot_lerobot.sim.expert import Plan

ELBOW = 2


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policy", type=Path, help="a pretrained_model folder")
    ap.add_argument("root", type=Path, help="the spectrobot-sim-dataset dataset root")
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--steps", type=int, default=40, help="chunk steps compared (at most the chunk size)")
    ap.add_argument("--expert_seed", type=int, default=0, help="the dataset's --expert_seed")
    args = ap.parse_args()
    ds = LeRobotDataset("local/shake_sort", root=args.root)
    policy, pre, post = load_policy(args.policy, ds.meta, "cpu")
    predict = ChunkPredictor(policy, pre, post)
    keys = list(policy.config.input_features)
    steps = min(args.steps, int(policy.config.chunk_size))
    starts = [int(i) for i in ds.meta.episodes["dataset_from_index"]]
    ends = [int(i) for i in ds.meta.episodes["dataset_to_index"]]
    mean, std = (np.asarray(ds.meta.stats["action"][k], dtype=np.float64) for k in ("mean", "std"))
    actions = np.stack(ds.hf_dataset.with_format("numpy")["action"])  # the demonstrator's, without decoding video
    print(f"{'episode':>7} {'moment':<10} {'elbow sd plan':>13} {'expert':>7} {'corr':>6}  "
          "mean |plan - expert| per joint (deg)")
    for ep in range(min(args.episodes, len(starts))):
        plan = Plan.draw(args.expert_seed, ep)
        for name, t in (("mid-lift", (plan.start("lift") + plan.end("lift")) / 2),
                        ("mid-shake", (plan.start("shake") + plan.end("shake")) / 2)):
            frame = starts[ep] + int(t * ds.fps)
            item = ds[frame]
            obs = {k: item[k].unsqueeze(0) for k in keys} | {"task": [item["task"]]}
            chunk = predict(obs)[0].numpy()[:steps] * std + mean  # normalised units back to degrees
            expert = actions[np.minimum(np.arange(frame, frame + steps), ends[ep] - 1)]
            corr = np.corrcoef(chunk[:, ELBOW], expert[:, ELBOW])[0, 1]
            error = " ".join(f"{e:5.1f}" for e in np.abs(chunk - expert).mean(axis=0))
            print(f"{ep:>7} {name:<10} {chunk[:, ELBOW].std():>13.1f} {expert[:, ELBOW].std():>7.1f} "
                  f"{corr:>6.2f}  {error}")


if __name__ == "__main__":
    main()
