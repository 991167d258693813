"""What the camera costs the control loop, with the raw sidecar off and on, in one run.

Eight cameras on the eight channels of one simulated source (paced, real time) at the widest condition
(200 kS/s, n_FFT 4096, 0-100 kHz) or another `--rate`/`--n-fft`, read by a 30 Hz control loop calling
`read_latest()` on every camera, as LeRobot's robots do. The modes alternate (off, on, off, on, ...) so
that a drifting machine load shows in both. Per mode it prints the loop's `read_latest()` latency, the
cameras' frame-tick time (the frame clock's work per camera and frame), the process CPU, the frames'
age when read, the samples lost and the sidecar's write rate.
Run: .venv/bin/python benchmarks/bench_camera.py [--seconds 20] [--rounds 2] [--cameras 8]
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from spectrobot_lerobot import SpectrobotCamera, SpectrobotCameraConfig
from spectrobot_lerobot.sources import SimulatedSourceConfig

LOOP_HZ = 30


def folder_bytes(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def run(mode: str, args: argparse.Namespace, raw_root: Path | None) -> dict[str, float]:
    cameras = []
    ticks: list[float] = []
    for channel in range(args.cameras):
        config = SpectrobotCameraConfig(source=SimulatedSourceConfig(channel=channel, sample_rate=args.rate),
                                        n_fft=args.n_fft, raw_dir=raw_root)
        cam = SpectrobotCamera(config)
        tick = cam._tick  # timed from outside: the frame clock calls the instance attribute joined at connect

        def timed(tick=tick) -> None:
            t0 = time.perf_counter()
            tick()
            ticks.append(time.perf_counter() - t0)

        cam._tick = timed
        cameras.append(cam)
    for cam in cameras:
        cam.connect()
    try:
        time.sleep(1.0)  # steady state
        ticks.clear()
        latency, age = [], []
        stale = 0
        cpu0, t0 = os.times(), time.perf_counter()
        bytes0 = folder_bytes(raw_root) if raw_root else 0
        next_loop = t0
        while time.perf_counter() - t0 < args.seconds:
            for cam in cameras:
                a = time.perf_counter()
                try:
                    cam.read_latest()
                except TimeoutError:  # a machine too busy for real time: counted, the run goes on
                    stale += 1
                    continue
                b = time.perf_counter()
                latency.append(b - a)
                age.append(b - cam.frame_info.timestamp)
            next_loop += 1.0 / LOOP_HZ
            time.sleep(max(0.0, next_loop - time.perf_counter()))
        wall = time.perf_counter() - t0
        cpu1 = os.times()
        written = (folder_bytes(raw_root) - bytes0) if raw_root else 0
        lost = sum(cam.frame_info.lost_samples for cam in cameras)
    finally:
        for cam in cameras:
            cam.disconnect()
    cpu = (cpu1.user - cpu0.user + cpu1.system - cpu0.system) / wall
    lat, tk, ag = np.array(latency) * 1e3, np.array(ticks) * 1e3, np.array(age) * 1e3
    return {"mode": mode, "lat_p50": np.median(lat), "lat_p99": np.percentile(lat, 99), "lat_max": lat.max(),
            "tick_p50": np.median(tk), "tick_p99": np.percentile(tk, 99), "age_p50": np.median(ag),
            "age_p99": np.percentile(ag, 99), "cpu": cpu * 100, "lost": lost, "mb_s": written / wall / 1e6,
            "stale": stale}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--cameras", type=int, default=8)
    ap.add_argument("--rate", type=float, default=200_000.0)
    ap.add_argument("--n-fft", type=int, default=4096)
    args = ap.parse_args()
    print(f"{args.cameras} cameras x {args.rate:g} S/s, n_FFT {args.n_fft}, a {LOOP_HZ} Hz loop calling "
          f"read_latest() on each; {args.seconds:g} s per mode, {args.rounds} rounds, modes alternating")
    print(f"{'sidecar':<8}{'read_latest ms p50/p99/max':>28}{'tick ms p50/p99':>17}{'frame age ms p50/p99':>22}"
          f"{'CPU %':>7}{'lost':>6}{'sidecar MB/s':>14}{'stale':>7}")
    work = Path(tempfile.mkdtemp(prefix="bench-camera-"))
    cpu: dict[str, list[float]] = {"off": [], "on": []}
    try:
        for r in range(args.rounds):
            for mode in ("off", "on"):
                raw = work / f"raw-{r}" if mode == "on" else None
                m = run(mode, args, raw)
                print(f"{m['mode']:<8}{m['lat_p50']:>10.3f} /{m['lat_p99']:>7.3f} /{m['lat_max']:>7.2f}"
                      f"{m['tick_p50']:>9.2f} /{m['tick_p99']:>6.2f}{m['age_p50']:>13.1f} /{m['age_p99']:>6.1f}"
                      f"{m['cpu']:>7.1f}{m['lost']:>6d}{m['mb_s']:>14.2f}{m['stale']:>7d}", flush=True)
                cpu[mode].append(m["cpu"])
                if raw is not None:
                    shutil.rmtree(raw)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    print("CPU % is of one core, the whole process (simulated source, cameras, sidecar writer, loop); stale: "
          "read_latest() calls that found no fresh frame (a machine too busy for real time).")
    ratio = np.mean(cpu["on"]) / np.mean(cpu["off"])
    print(f"process CPU with the sidecar on / off: {ratio:.3f} (the floor: <= 1.05)")


if __name__ == "__main__":
    main()
