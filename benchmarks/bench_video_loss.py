"""How lossy is LeRobot's video storage on tactile spectrograms?

Makes the camera's frames for a few simulated shake-sort episodes (the env steps the same world and
engine the camera uses), stores them the ways `lerobot-record` can (LeRobot's own encoder and decoder:
default AV1 crf 30, h264 crf 0, and `--dataset.video=false`, which keeps PNG images), decodes them and
prints the grey-level error against the frames the camera produced.
Run: .venv/bin/python benchmarks/bench_video_loss.py [--frames 300]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
from lerobot.configs.video import RGBEncoderConfig
from lerobot.datasets.video_utils import decode_video_frames, encode_video_frames
from PIL import Image

from spectrobot_lerobot.sim.env import ShakeSortEnv
from spectrobot_lerobot.sim.expert import expert_action

FPS = 30
SETTINGS = [  # label, encoder (None: PNG images, i.e. --dataset.video=false)
    ("AV1 crf 30 (LeRobot default)", RGBEncoderConfig()),
    ("AV1 crf 10", RGBEncoderConfig(crf=10)),
    ("h264 crf 0", RGBEncoderConfig(vcodec="h264", crf=0)),
    ("h264 crf 0 yuv444p", RGBEncoderConfig(vcodec="h264", crf=0, pix_fmt="yuv444p")),
    ("--dataset.video=false (PNG)", None),
]


def tactile_frames(n: int) -> np.ndarray:
    env = ShakeSortEnv()
    frames, seed = [], 0
    obs, _ = env.reset(seed=seed)
    while len(frames) < n:
        frames.append(obs["pixels"]["tactile"])
        obs, _, terminated, _, _ = env.step(expert_action(env.episode, env.world.time, 0))
        if terminated:
            seed += 1
            obs, _ = env.reset(seed=seed)
    return np.stack(frames)


def round_trip(frames: np.ndarray, encoder: RGBEncoderConfig | None, work: Path) -> tuple[np.ndarray, int]:
    imgs = work / "imgs"
    imgs.mkdir(parents=True)
    for i, f in enumerate(frames):
        Image.fromarray(f).save(imgs / f"frame-{i:06d}.png")
    if encoder is None:
        decoded = np.stack([np.asarray(Image.open(imgs / f"frame-{i:06d}.png")) for i in range(len(frames))])
        return decoded, sum(p.stat().st_size for p in imgs.iterdir())
    video = work / "v.mp4"
    encode_video_frames(imgs, video, FPS, video_encoder=encoder, overwrite=True)
    ts = [i / FPS for i in range(len(frames))]
    decoded = decode_video_frames(video, ts, tolerance_s=0.5 / FPS, backend="pyav", return_uint8=True)
    return decoded.numpy().transpose(0, 2, 3, 1), video.stat().st_size


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=300)
    args = ap.parse_args()
    frames = tactile_frames(args.frames)
    print(f"{len(frames)} tactile frames {frames.shape[1:]} from the simulated shake-sort episodes")
    print(f"{'storage':<32}{'mean |err|':>11}{'max |err|':>10}{'pixels off':>11}{'kB/frame':>10}{'s':>6}")
    for label, encoder in SETTINGS:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            decoded, size = round_trip(frames, encoder, Path(tmp))
            took = time.perf_counter() - t0
        err = np.abs(decoded.astype(np.int16) - frames.astype(np.int16))
        print(f"{label:<32}{err.mean():>11.3f}{err.max():>10d}{(err > 0).mean():>10.1%}"
              f"{size / len(frames) / 1e3:>10.2f}{took:>6.1f}", flush=True)


if __name__ == "__main__":
    main()
