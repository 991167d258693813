"""One tactile frame per content class, side by side, taken from a recorded dataset's video.

For each class the first episode with that content (labels from the robot's `labels_path`) gives the
frame at the end of its shake (the expert's timing), decoded from `observation.images.tactile`.
Run: .venv/bin/python examples/shake_sort_classes.py --root DATASET --labels LABELS.jsonl --out classes.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np
from lerobot.datasets import LeRobotDataset

from spectrobot_lerobot.episodes import CONTENT_CLASSES, read_episodes
from spectrobot_lerobot.sim.expert import Plan


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", type=Path, required=True, help="the lerobot-record --dataset.root")
    ap.add_argument("--labels", type=Path, required=True, help="the robot's --robot.labels_path")
    ap.add_argument("--seed", type=int, default=0, help="the expert's --teleop.seed")
    ap.add_argument("--out", type=Path, default=Path("outputs/shake_sort/classes.png"))
    args = ap.parse_args()

    ds = LeRobotDataset("local/shake_sort", root=args.root)
    starts = ds.meta.episodes["dataset_from_index"]
    ends = ds.meta.episodes["dataset_to_index"]
    by_class = {}
    for label in read_episodes([args.labels]):
        if label.true not in by_class and label.episode < ds.meta.total_episodes:
            by_class[label.true] = label
    tiles = []
    for content in CONTENT_CLASSES:
        label = by_class.get(content)
        if label is None:
            tile = np.zeros((224, 224, 3), np.uint8)
            print(f"{content:>10}: not recorded (record at least 4 episodes)")
        else:
            shake_end = sum(Plan.draw(args.seed, label.episode).durations[:5])
            index = min(int(starts[label.episode]) + int(shake_end * ds.fps), int(ends[label.episode]) - 1)
            tile = np.round(ds[index]["observation.images.tactile"].numpy().transpose(1, 2, 0) * 255).astype(np.uint8)
            print(f"{content:>10}: episode {label.episode}, frame {index} (t = {shake_end:.1f} s), "
                  f"delivered to {label.chosen}, grey mean {tile[:, :, 0].mean():.1f}, max {tile.max()}")
        tile = tile.copy()
        cv2.putText(tile, content, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (255, 255, 255), 1, cv2.LINE_AA)
        tiles.append(tile)
        tiles.append(np.full((224, 4, 3), 128, np.uint8))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(args.out), np.concatenate(tiles[:-1], axis=1))
    print(f"wrote {args.out}: newest column right, 0 Hz bottom to 10 kHz top, fixed dB window")


if __name__ == "__main__":
    main()
