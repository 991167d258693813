"""One tactile frame per content class, side by side, taken from a recorded dataset's video.

For each class the first episode with that content (labels from the robot's `labels_path`) gives the
frame at the end of its shake (the expert's timing), decoded from `observation.images.tactile`, drawn with
its frequency axis (Hz), time axis (s) and dB colorbar.
Run: .venv/bin/python examples/shake_sort_classes.py --root DATASET --labels LABELS.jsonl --out classes.png
     [--camera "{source: {type: sim_world, sample_rate: 20000}, n_fft: 512}"]   (the recording's camera)
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import yaml
from lerobot.datasets import LeRobotDataset

from spectrobot_lerobot.cli import figures
from spectrobot_lerobot.cli.report import NAMES
from spectrobot_lerobot.config import camera_config
from spectrobot_lerobot.episodes import CONTENT_CLASSES, read_episodes
from spectrobot_lerobot.sim.expert import Plan


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", type=Path, required=True, help="the lerobot-record --dataset.root")
    ap.add_argument("--labels", type=Path, required=True, help="the robot's --robot.labels_path")
    ap.add_argument("--seed", type=int, default=0, help="the expert's --teleop.seed")
    ap.add_argument("--camera", default="{source: {type: sim_world}}", help="the recording's camera settings")
    ap.add_argument("--out", type=Path, default=Path("outputs/shake_sort/classes.png"))
    args = ap.parse_args()

    settings = camera_config(yaml.safe_load(args.camera)).spectrogram_settings()
    ds = LeRobotDataset("local/shake_sort", root=args.root)
    starts = ds.meta.episodes["dataset_from_index"]
    ends = ds.meta.episodes["dataset_to_index"]
    by_class = {}
    for label in read_episodes([args.labels]):
        if label.true not in by_class and label.episode < ds.meta.total_episodes:
            by_class[label.true] = label
    fig = figures.figure(16.0, 4.2)
    axes = fig.subplots(1, len(CONTENT_CLASSES), sharey=True)
    for ax, content in zip(axes, CONTENT_CLASSES, strict=True):
        label = by_class.get(content)
        if label is None:
            tile = np.zeros((settings.height, settings.width, 3), np.uint8)
            title = f"{NAMES[content]}: not recorded"
            print(f"{content:>10}: not recorded (record at least 4 episodes)")
        else:
            shake_end = Plan.draw(args.seed, label.episode).end("shake")
            index = min(int(starts[label.episode]) + int(shake_end * ds.fps), int(ends[label.episode]) - 1)
            tile = np.round(ds[index]["observation.images.tactile"].numpy().transpose(1, 2, 0) * 255).astype(np.uint8)
            title = f"{NAMES[content]} (episode {label.episode}, t = {shake_end:.1f} s)"
            print(f"{content:>10}: episode {label.episode}, frame {index} (t = {shake_end:.1f} s), "
                  f"delivered to {label.chosen}, grey mean {tile[:, :, 0].mean():.1f}, max {tile.max()}")
        figures.show_spectrogram(ax, tile, settings, "g", colorbar=content == CONTENT_CLASSES[-1], title=title)
        if ax is not axes[0]:
            ax.set_ylabel("")
    fig.suptitle(f"The tactile image at the end of the shake, per box content ({figures.settings_line(settings)})",
                 fontsize=10)
    figures.save(fig, args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
