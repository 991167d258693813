"""Closed loop, step by step: where does a trained policy's shake differ from the demonstrator's?

Plays held-out episodes of the shake-sort env twice, once driven by the policy (observations prepared as
lerobot-eval prepares them) and once by the demonstrator, and prints per episode: the held box's peak
acceleration (g) and the control step that set it, the demonstrator's plan phase at that step, whether that
step lies within one step of a new action chunk (the policy replans every n_action_steps), the largest
joint-target jump (deg) of the steps that led into it, and the largest inside and outside the shake. Then,
over all episodes, the share of policy peaks at a chunk hand-over. `--out` writes every step (time,
phase, targets, the running peak) as JSON for plots. Diagnoses, it asserts nothing.
Run: .venv/bin/python examples/rollout_trace.py POLICY_DIR DATASET_ROOT [--episodes 8] [--seed 1000]
     [--tactile "{height: 64, n_fft: 512}"] [--top 48x64] [--out outputs/trace.json]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch
import yaml
from lerobot.datasets import LeRobotDataset
from lerobot.envs.utils import preprocess_observation

from spectrobot_lerobot.analysis.predictor import load_policy
from spectrobot_lerobot.sim.env import TASK, ShakeSortEnv
from spectrobot_lerobot.sim.expert import PHASE_NAMES, Plan, expert_action


def phase_at(plan: Plan, t: float) -> str:
    """The demonstrator's phase at `t` s into the episode (the policy's own timeline may lag or lead it)."""
    return PHASE_NAMES[min(plan.phase_index(t), len(PHASE_NAMES) - 1)]


def play(env: ShakeSortEnv, seed: int, expert_seed: int, act) -> dict:
    """One episode; `act(obs, step)` gives the joint targets, or None for the demonstrator's."""
    obs, _ = env.reset(seed=seed)
    ep = env.episode
    plan = Plan.draw(expert_seed, ep.index)
    steps = []
    peak, done = 0.0, False
    while not done:
        t = env.world.time - ep.start_time
        action = act(obs, len(steps))
        if action is None:
            action = expert_action(ep, env.world.time, expert_seed)
        obs, _, terminated, truncated, _ = env.step(action)
        done = terminated or truncated or len(steps) + 1 >= (env.episode_length or 360)
        steps.append({"t": round(t, 4), "phase": phase_at(plan, t), "target": [float(a) for a in action],
                      "peak_g": ep.peak_g, "new_peak": bool(ep.peak_accel > peak + 1e-9)})
        peak = ep.peak_accel
    return {"episode": ep.index, "content": ep.content, "delivered": ep.delivered, "peak_g": ep.peak_g,
            "steps": steps}


def summary(run: dict, chunk: int | None) -> dict:
    steps = run["steps"]
    peak_step = max((i for i, s in enumerate(steps) if s["new_peak"]), default=0)
    targets = np.array([s["target"] for s in steps])
    jumps = np.abs(np.diff(targets, axis=0)).max(axis=1)  # step i+1's largest joint-target change
    shake = np.array([s["phase"] == "shake" for s in steps[1:]])
    around = jumps[max(0, peak_step - 2):peak_step + 1]  # the target changes that led into the peak's step
    return {"peak_g": run["peak_g"], "peak_step": peak_step, "peak_phase": steps[peak_step]["phase"],
            "handover": None if chunk is None else bool(peak_step % chunk in (0, 1, chunk - 1)),
            "jump_at_peak": float(around.max()) if len(around) else 0.0,
            "jump_shake": float(jumps[shake].max()) if shake.any() else 0.0,
            "jump_other": float(jumps[~shake].max()) if (~shake).any() else 0.0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policy", type=Path, help="a pretrained_model folder")
    ap.add_argument("root", type=Path, help="the dataset it was trained on (for its features)")
    ap.add_argument("--episodes", type=int, default=8)
    ap.add_argument("--seed", type=int, default=1000, help="the first reset seed (lerobot-eval's default)")
    ap.add_argument("--tactile", default="{height: 64, n_fft: 512}", help="the camera settings it was trained with")
    ap.add_argument("--top", default="48x64", help="top camera HEIGHTxWIDTH it was trained with")
    ap.add_argument("--expert_seed", type=int, default=0)
    ap.add_argument("--out", type=Path, help="every step of every episode as JSON")
    args = ap.parse_args()
    height, width = (int(v) for v in args.top.lower().split("x"))
    ds = LeRobotDataset("local/shake_sort", root=args.root)
    policy, pre, post = load_policy(args.policy, ds.meta, "cpu")
    chunk = int(getattr(policy.config, "n_action_steps", 1))
    env = ShakeSortEnv(tactile=yaml.safe_load(args.tactile), top_height=height, top_width=width, box_spread=0,
                       episode_length=360, expert_seed=args.expert_seed)

    def policy_act(obs: dict, step: int) -> np.ndarray:
        if step == 0:
            policy.reset()
        batch = preprocess_observation({"pixels": {k: v[None] for k, v in obs["pixels"].items()},
                                        "agent_pos": obs["agent_pos"][None]}) | {"task": [TASK]}
        with torch.inference_mode():
            return post(policy.select_action(pre(batch)))[0].numpy()

    runs = []
    print(f"{'episode':>7} {'content':>10} {'who':>6} {'bin ok':>6} {'peak g':>7} {'at step':>7} {'phase':>7} "
          f"{'hand-over':>9} {'jump there':>10} {'max jump shake/other (deg)':>26}")
    for n in range(args.episodes):
        for who, act in (("policy", policy_act), ("expert", lambda obs, step: None)):
            run = play(env, args.seed + n, args.expert_seed, act)
            s = summary(run, chunk if who == "policy" else None)
            runs.append({"who": who, **run, "summary": s})
            ok = run["delivered"] == run["content"]
            hand = "-" if s["handover"] is None else ("yes" if s["handover"] else "no")
            jumps = f"{s['jump_shake']:.2f}/{s['jump_other']:.2f}"
            print(f"{run['episode']:>7} {run['content']:>10} {who:>6} {ok!s:>6} {s['peak_g']:>7.2f} "
                  f"{s['peak_step']:>7} {s['peak_phase']:>7} {hand:>9} {s['jump_at_peak']:>10.2f} {jumps:>26}")
    mine = [r["summary"] for r in runs if r["who"] == "policy"]
    at_handover = sum(bool(s["handover"]) for s in mine)
    print(f"policy peaks within a step of a chunk hand-over (every {chunk} steps): {at_handover} of {len(mine)} "
          f"(by chance: {3 * len(mine) / chunk:.1f})")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(runs))
        print(f"every step: {args.out}")


if __name__ == "__main__":
    main()
