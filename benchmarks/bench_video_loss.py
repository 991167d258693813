"""How lossy is LeRobot's video storage on tactile spectrograms, and what does lossless cost?

Makes the camera's frames for a few simulated shake-sort episodes (the env steps the same world and
engine the camera uses), stores them the ways `lerobot-record` can (LeRobot's own encoder and decoder:
default AV1 crf 30, AV1 crf 10, h264 crf 0 with and without full-resolution chroma, and
`--dataset.video=false`, which keeps PNG images), decodes them and prints the grey-level error against the
frames the camera produced, the disk per frame and the encode time. LeRobot 0.6 applies one
`--dataset.rgb_encoder` to every camera of a dataset, so the same settings are also measured on the
simulated robot's RGB `top` camera: what lossless tactile storage costs the other cameras.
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
    ("h264 crf 0 yuvj444p ultrafast *", RGBEncoderConfig(vcodec="h264", crf=0, pix_fmt="yuvj444p", preset="ultrafast")),
    ("--dataset.video=false (PNG)", None),
]


def episode_frames(n: int) -> dict[str, np.ndarray]:
    """n frames of each camera (tactile, top) over consecutive expert episodes, one per class in turn."""
    env = ShakeSortEnv()
    frames: dict[str, list[np.ndarray]] = {"tactile": [], "top": []}
    seed = 0
    obs, _ = env.reset(seed=seed)
    while len(frames["tactile"]) < n:
        for name in frames:
            frames[name].append(obs["pixels"][name])
        obs, _, terminated, _, _ = env.step(expert_action(env.episode, env.world.time, 0))
        if terminated:
            seed += 1
            obs, _ = env.reset(seed=seed)
    return {name: np.stack(f) for name, f in frames.items()}


def round_trip(frames: np.ndarray, encoder: RGBEncoderConfig | None, work: Path) -> tuple[np.ndarray, int, float]:
    """Decoded frames, bytes on disk, encode seconds (PNG: writing the images)."""
    imgs = work / "imgs"
    imgs.mkdir(parents=True)
    t0 = time.perf_counter()
    for i, f in enumerate(frames):
        Image.fromarray(f).save(imgs / f"frame-{i:06d}.png")
    png_s = time.perf_counter() - t0
    if encoder is None:
        decoded = np.stack([np.asarray(Image.open(imgs / f"frame-{i:06d}.png")) for i in range(len(frames))])
        return decoded, sum(p.stat().st_size for p in imgs.iterdir()), png_s
    video = work / "v.mp4"
    t0 = time.perf_counter()
    encode_video_frames(imgs, video, FPS, video_encoder=encoder, overwrite=True)
    encode_s = time.perf_counter() - t0
    ts = [i / FPS for i in range(len(frames))]
    decoded = decode_video_frames(video, ts, tolerance_s=0.5 / FPS, backend="pyav", return_uint8=True)
    return decoded.numpy().transpose(0, 2, 3, 1), video.stat().st_size, encode_s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=300)
    args = ap.parse_args()
    cameras = episode_frames(args.frames)
    for name, frames in cameras.items():
        print(f"\n{name}: {len(frames)} frames {frames.shape[1:]} from the simulated shake-sort episodes")
        print(f"{'storage':<34}{'mean |err|':>11}{'max |err|':>10}{'pixels off':>11}{'kB/frame':>10}"
              f"{'encode ms/frame':>16}")
        for label, encoder in SETTINGS:
            with tempfile.TemporaryDirectory() as tmp:
                decoded, size, encode_s = round_trip(frames, encoder, Path(tmp))
            err = np.abs(decoded.astype(np.int16) - frames.astype(np.int16))
            print(f"{label:<34}{err.mean():>11.3f}{err.max():>10d}{(err > 0).mean():>10.1%}"
                  f"{size / len(frames) / 1e3:>10.2f}{encode_s / len(frames) * 1e3:>16.2f}", flush=True)
    print("\n* the shipped setting (configs/record_*.yaml, the README's commands); encode time is LeRobot's "
          "encode_video_frames from PNG files (the PNG row: writing those files)")


if __name__ == "__main__":
    main()
