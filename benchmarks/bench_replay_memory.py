"""Re-rendering's memory: the peak RSS of replaying every delivered frame of a long sidecar, streamed chunk by
chunk (replay.SessionRenderer, what spectrobot-rerender uses) against holding the channel in memory first
(RawSession.samples, as re-rendering did before). Each in a fresh process, so one peak does not hide another.

A sidecar of `--seconds` of one 200 kS/s channel (float64: 1.6 MB/s) with a frame and a delivery every 1/30 s
is written first (RawRecorder, synthetic noise).
Run: .venv/bin/python benchmarks/bench_replay_memory.py [--seconds 60]
"""

from __future__ import annotations

import argparse
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

RATE = 200_000.0
FPS = 30


def write(root: Path, seconds: float) -> Path:
    from spectrobot_lerobot import SpectrobotCameraConfig
    from spectrobot_lerobot.sidecar import RawChannel, RawRecorder
    from spectrobot_lerobot.sources import SimulatedSourceConfig
    from spectrobot_lerobot.sources.base import SampleBlock

    config = SpectrobotCameraConfig(source=SimulatedSourceConfig(sample_rate=RATE), n_fft=4096)
    rec = RawRecorder(root, "bench", config, [RawChannel("ch0", "g", RATE)])
    rng = np.random.default_rng(0)
    step = int(RATE / FPS)
    for k in range(int(seconds * FPS)):
        while rec._queued_samples > RATE:  # the writer keeps up: nothing dropped
            time.sleep(0.01)
        rec.blocks(0, [SampleBlock(rng.standard_normal(step) * 1e-3, k * step, k * step / RATE, RATE)])
        rec.frame(k + 1, [(k + 1) * step - 1], (k + 1) * step / RATE, time.monotonic(), 0)
        rec.delivered(k + 1, "read_latest")
    rec.close()
    assert rec.dropped_samples == 0
    return rec.folder


def rss() -> int:
    """Resident bytes now (Linux)."""
    return int(Path("/proc/self/statm").read_text().split()[1]) * resource.getpagesize()


def replay(folder: str, mode: str) -> None:
    from spectrobot_lerobot.replay import SessionRenderer, deliveries
    from spectrobot_lerobot.sidecar import read_session

    session = read_session(folder)
    made = deliveries([session])
    renderer = SessionRenderer(session, session.config())
    renderer.image(made[0].newest)  # the engine's buffers exist: what follows is the samples' cost
    base = peak = rss()
    held = session.samples(0) if mode == "in-memory" else None  # the old way: the channel first, then frames
    for d in made:
        renderer.image(d.newest)
        peak = max(peak, rss())
    del held
    print(f"{mode:<10} {len(made)} frames: resident memory at most {(peak - base) / 1e6:.1f} MB above the "
          "renderer's own")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--replay", nargs=2, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.replay:
        replay(*args.replay)
        return
    work = Path(tempfile.mkdtemp(prefix="bench-replay-"))
    try:
        folder = write(work, args.seconds)
        size = sum(p.stat().st_size for p in (folder / "ch0").glob("chunk-*.npy"))
        print(f"sidecar: {args.seconds:g} s of one {RATE:g} S/s channel, {size / 1e6:.0f} MB of chunks")
        for mode in ("streamed", "in-memory"):
            subprocess.run([sys.executable, __file__, "--replay", str(folder), mode], check=True)
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
