"""Stream the simulated tactile camera for a few seconds: a PNG strip of frames and printed frame statistics.

Run: .venv/bin/python examples/stream_simulated.py --seconds 4 --out outputs/stream
Any camera setting can be given as one mapping, as in --robot.cameras:
  --camera "{n_fft: 64, source: {type: simulated, sample_rate: 200000, channel: 3}}"
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import cv2
import numpy as np
import yaml

from spectrobot_lerobot import SpectrobotCamera
from spectrobot_lerobot.config import camera_config


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--frames-in-strip", type=int, default=6)
    ap.add_argument("--out", type=Path, default=Path("outputs/stream"))
    ap.add_argument("--camera", default="{}", metavar="MAPPING", help="camera settings, as in --robot.cameras")
    args = ap.parse_args()

    cfg = camera_config(yaml.safe_load(args.camera))
    cam = SpectrobotCamera(cfg)
    s = cfg.spectrogram_settings()
    print(f"{cam}: {s.sample_rate:g} S/s, n_fft {s.n_fft}, {s.f_min:g}-{s.band_max:g} Hz, "
          f"{s.seconds:.2f} s per image, dB window [{s.db_min:g}, {s.db_max:g}]")
    cam.connect()
    frames, infos = [], []
    t_end = time.perf_counter() + args.seconds
    try:
        while time.perf_counter() < t_end:
            frames.append(cam.async_read(timeout_ms=1000))
            infos.append(cam.frame_info)
    finally:
        cam.disconnect()
    elapsed = infos[-1].timestamp - infos[0].timestamp
    print(f"frames: {len(frames)} in {elapsed:.2f} s = {(len(frames) - 1) / elapsed:.1f} fps "
          f"(configured {cfg.fps}); samples: {infos[-1].newest_index - infos[0].newest_index} "
          f"({(infos[-1].newest_index - infos[0].newest_index) / elapsed:.0f} S/s); "
          f"lost: {infos[-1].lost_samples}")
    last = frames[-1][:, :, 0]
    print(f"last frame: shape {frames[-1].shape} {frames[-1].dtype}, grey mean {last.mean():.1f}, "
          f"min {last.min()}, max {last.max()}, black columns {(last.max(axis=0) == 0).sum()}")
    picks = np.linspace(0, len(frames) - 1, min(args.frames_in_strip, len(frames))).astype(int)
    gap = np.full((frames[0].shape[0], 4, 3), 128, np.uint8)
    strip = np.concatenate([x for i in picks for x in (frames[i], gap)][:-1], axis=1)
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "frames.png"
    cv2.imwrite(str(path), strip)
    print(f"wrote {path} ({len(picks)} frames, oldest left; each: newest column right, low frequencies bottom)")


if __name__ == "__main__":
    main()
