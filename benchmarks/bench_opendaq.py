"""8 tactile cameras x 200 kS/s from one openDAQ server over loopback: losses, CPU and memory.

    .venv/bin/python benchmarks/bench_opendaq.py [--duration 60] [--cameras 8] [--rate 200000]

Starts `tests/opendaq/server.py` (the openDAQ reference device with N channels), connects N
SpectrobotCameras to it over daq.nd://127.0.0.1 and reads every camera at its frame rate, as a
LeRobot loop would. Prints samples received vs expected, samples lost, this client's CPU in % of one
core (openDAQ's native threads and the spectrograms included) and its memory growth after warm-up.
Floors: 0 lost, < 20 MB growth over 60 s, < 30 % of one core. openDAQ's discovery must not leave the
machine, so the script re-runs itself in a private network namespace (unshare -rn) when needed.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SERVER = ROOT / "tests" / "opendaq" / "server.py"
NETNS_SETUP = "ip link set lo up; ip link add v0 type veth peer name v1; ip link set v0 up; ip link set v1 up"
PORT = 7440
WARMUP_S = 10.0


def private_netns() -> bool:
    lines = Path("/proc/net/dev").read_text().splitlines()[2:]
    return {line.split(":", 1)[0].strip() for line in lines if ":" in line} == {"lo", "v0", "v1"}


def reexec_in_netns() -> None:
    os.execvp("unshare", ["unshare", "-rn", "sh", "-c", f'{NETNS_SETUP}; exec "$0" "$@"',
                          sys.executable, *sys.argv])


def rss_mb() -> float:
    pages = int(Path("/proc/self/statm").read_text().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 1e6


def cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def start_server(channels: int, rate: float) -> subprocess.Popen[str]:
    server = subprocess.Popen(
        [sys.executable, str(SERVER), "--port", str(PORT), "--channels", str(channels), "--rate", str(rate),
         "--frequency", "5000", "--amplitude", "0.5", "--noise", "0.05"],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    assert server.stdout is not None
    if "READY" not in server.stdout.readline():
        server.kill()
        raise SystemExit("the openDAQ server did not start")
    return server


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=60.0, help="measured seconds (after a 10 s warm-up)")
    p.add_argument("--cameras", type=int, default=8)
    p.add_argument("--rate", type=float, default=200_000.0)
    p.add_argument("--n-fft", type=int, default=512)
    args = p.parse_args()
    if not private_netns():
        reexec_in_netns()

    from spectrobot_lerobot.camera import SpectrobotCamera
    from spectrobot_lerobot.config import SpectrobotCameraConfig

    server = start_server(args.cameras, args.rate)
    cameras = [SpectrobotCamera(SpectrobotCameraConfig(
        source="opendaq", connection=f"daq.nd://127.0.0.1:{PORT}", channel=f"AI{i}", sample_rate=args.rate,
        n_fft=args.n_fft, db_min=-70, db_max=40)) for i in range(args.cameras)]
    try:
        for cam in cameras:
            cam.connect()
        period = 1 / 30
        run(cameras, WARMUP_S, period)
        start = [c.frame_info for c in cameras]
        mem0, cpu0, t0 = rss_mb(), cpu_s(), time.monotonic()
        run(cameras, args.duration, period)
        end = [c.frame_info for c in cameras]
        mem1, cpu1, t1 = rss_mb(), cpu_s(), time.monotonic()
    finally:
        for cam in cameras:
            if cam.is_connected:
                cam.disconnect()
        server.terminate()
        server.wait(10)

    lost = sum(e.lost_samples - s.lost_samples for s, e in zip(start, end, strict=True))
    received = sum(e.newest_index - s.newest_index for s, e in zip(start, end, strict=True)) - lost
    expected = args.cameras * args.rate * (t1 - t0)
    cpu_pct = 100 * (cpu1 - cpu0) / (t1 - t0)
    print(f"cameras {args.cameras} x {args.rate:g} S/s, n_fft {args.n_fft}, {t1 - t0:.1f} s measured")
    print(f"samples received {received} / expected {expected:.0f} ({100 * received / expected:.2f} %)")
    print(f"memory growth {mem1 - mem0:+.1f} MB (rss {mem0:.1f} -> {mem1:.1f} MB)")
    print(f"lost samples {lost}  client CPU {cpu_pct:.1f} % of one core")
    return 0


def run(cameras: list, seconds: float, period: float) -> None:
    """Read every camera at its frame rate, like a recording loop."""
    deadline = time.monotonic() + seconds
    next_tick = time.monotonic()
    while time.monotonic() < deadline:
        for cam in cameras:
            cam.read_latest(max_age_ms=5000)  # generous: a shared 2-core machine stalls at times
        next_tick += period
        time.sleep(max(0.0, next_tick - time.monotonic()))


if __name__ == "__main__":
    sys.exit(main())
