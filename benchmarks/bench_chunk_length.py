"""Can ACT's transformer learn the shake from one frame of joint positions, and how does that depend on the
chunk length? (issue 20: why the policy does not shake)

Trained in this process on a recipe dataset's joint positions and actions only (no image: the state is
also given as ACT's environment state, which ACT accepts in place of a camera), batch 8, AdamW, the
recipe's reduced ACT (dim 256, feed-forward 1024, 2 encoder layers, 1 decoder layer, no VAE). Beside it,
a plain MLP on the same input (6 -> 512 -> 512 -> chunk x 6). After each number of samples seen, the plan in
the middle of the shake of the held-out episodes (the dataset's last 10) against the demonstrator's: the
elbow's standard deviation over the chunk's first `min(40, chunk)` actions and their correlation (the
demonstrator's elbow moves by ~11-12 deg sd there; a flat plan by < 1).

Run: .venv/bin/python benchmarks/bench_chunk_length.py DATASET_ROOT [--models act:100 act:20 mlp:100]
     [--samples 8000 16000 32000] [--lr 1e-4]
Prints one line per model and mark; no floor (a diagnostic). ~2 min per ACT model at 32,000 samples (chunk
20) on one core, ~6 min at chunk 100.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.datasets import LeRobotDataset
from lerobot.policies.act.configuration_act import ACTConfig
from lerobot.policies.act.modeling_act import ACTPolicy

from spectrobot_lerobot.sim.expert import Plan

ELBOW, HELD_OUT, BATCH = 2, 10, 8


class Data:
    """States, actions and action chunks of a dataset, normalised with its own mean and std."""

    def __init__(self, root: Path, chunk: int, expert_seed: int) -> None:
        hf = LeRobotDataset("local/shake_sort", root=root).hf_dataset.with_format("numpy")
        state = np.stack(hf["observation.state"]).astype(np.float32)
        self.action = np.stack(hf["action"]).astype(np.float32)
        episode, frame = np.asarray(hf["episode_index"]), np.asarray(hf["frame_index"])
        index = np.arange(len(state))
        last = np.array([index[episode == e].max() for e in episode])
        ahead = index[:, None] + np.arange(chunk)[None]
        self.pad = torch.from_numpy(ahead > last[:, None])  # steps past the episode's end: ACT's action_is_pad
        self.chunks = np.minimum(ahead, last[:, None])
        self.mean, self.std = self.action.mean(0), self.action.std(0) + 1e-6
        self.x = torch.from_numpy((state - state.mean(0)) / (state.std(0) + 1e-6))
        self.y = torch.from_numpy((self.action - self.mean) / self.std)
        episodes = sorted(set(episode.tolist()))
        held_out = episodes[-HELD_OUT:]
        self.train = index[~np.isin(episode, held_out)]
        self.mid_shake = np.array([index[(episode == e) & (frame == int(_mid_shake_s(expert_seed, e) * 30))][0]
                                   for e in held_out])


def _mid_shake_s(expert_seed: int, episode: int) -> float:
    plan = Plan.draw(expert_seed, episode)
    return (plan.start("shake") + plan.end("shake")) / 2


def act_model(chunk: int) -> ACTPolicy:
    features = {"observation.state": PolicyFeature(FeatureType.STATE, (6,)),
                "observation.environment_state": PolicyFeature(FeatureType.ENV, (6,))}
    config = ACTConfig(device="cpu", pretrained_backbone_weights=None, dim_model=256, dim_feedforward=1024,
                       n_encoder_layers=2, n_decoder_layers=1, use_vae=False, chunk_size=chunk,
                       n_action_steps=min(10, chunk), input_features=features,
                       output_features={"action": PolicyFeature(FeatureType.ACTION, (6,))})
    return ACTPolicy(config)


def run(kind: str, chunk: int, data: Data, marks: list[int], lr: float) -> None:
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    if kind == "act":
        model = act_model(chunk)
        params = model.get_optim_params()

        def loss_of(b: np.ndarray) -> torch.Tensor:
            batch = {"observation.state": data.x[b], "observation.environment_state": data.x[b],
                     "action": data.y[data.chunks[b]], "action_is_pad": data.pad[b]}
            return model.forward(batch)[0]

        def plan(rows: np.ndarray) -> np.ndarray:
            return model.model({"observation.state": data.x[rows], "observation.environment_state": data.x[rows]})[0]
    else:
        model = torch.nn.Sequential(torch.nn.Linear(6, 512), torch.nn.ReLU(), torch.nn.Linear(512, 512),
                                    torch.nn.ReLU(), torch.nn.Linear(512, chunk * 6))
        params = model.parameters()

        def loss_of(b: np.ndarray) -> torch.Tensor:
            return (model(data.x[b]).view(-1, chunk, 6) - data.y[data.chunks[b]]).abs().mean()

        def plan(rows: np.ndarray) -> np.ndarray:
            return model(data.x[rows]).view(-1, chunk, 6)
    optimizer = torch.optim.AdamW(params, lr=lr, weight_decay=1e-4)
    steps, seen, start = min(40, chunk), 0, time.perf_counter()
    model.train()
    for mark in marks:
        while seen < mark:
            loss = loss_of(rng.choice(data.train, BATCH))
            optimizer.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
            optimizer.step()
            seen += BATCH
        model.eval()
        with torch.no_grad():
            planned = plan(data.mid_shake).numpy()[:, :steps] * data.std + data.mean
        model.train()
        expert = data.action[data.chunks[data.mid_shake][:, :steps]]
        corr = np.mean([np.corrcoef(p[:, ELBOW], e[:, ELBOW])[0, 1] for p, e in zip(planned, expert, strict=True)])
        print(f"{kind}:{chunk:<4} {seen:>7} samples: mid-shake elbow sd plan {planned[:, :, ELBOW].std(1).mean():5.1f} "
              f"deg, demonstrator {expert[:, :, ELBOW].std(1).mean():5.1f} deg, correlation {corr:5.2f} "
              f"({time.perf_counter() - start:.0f} s)", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("root", type=Path, help="a spectrobot-sim-dataset dataset root (the recipe's)")
    ap.add_argument("--models", nargs="+", default=["act:100", "act:20", "mlp:100"], help="kind:chunk, kind act or mlp")
    ap.add_argument("--samples", nargs="+", type=int, default=[8000, 16000, 32000])
    ap.add_argument("--lr", type=float, default=1e-4)
    ap.add_argument("--expert_seed", type=int, default=0, help="the dataset's --expert_seed")
    args = ap.parse_args()
    torch.set_num_threads(1)
    for spec in args.models:
        kind, _, chunk = spec.partition(":")
        if kind not in ("act", "mlp") or not chunk.isdigit() or int(chunk) < 1:
            raise SystemExit(f"--models {spec!r} is invalid: give kind:chunk, kind act or mlp, e.g. act:20")
        run(kind, int(chunk), Data(args.root, int(chunk), args.expert_seed), sorted(args.samples), args.lr)


if __name__ == "__main__":
    main()
