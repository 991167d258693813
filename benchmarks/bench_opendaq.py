"""8 tactile cameras x 200 kS/s from one openDAQ server over loopback: losses, CPU and memory.

    .venv/bin/python benchmarks/bench_opendaq.py [--duration 60] [--cameras 8] [--rate 200000]

Starts `tests/opendaq/server.py` (the openDAQ reference device with N channels), connects N
SpectrobotCameras to it over daq.nd://127.0.0.1 and reads every camera at its frame rate, as a
LeRobot loop would. After a 10 s warm-up (connections up, the first gen-2 GC and numpy's FFT caches
done: RSS is flat from about 6 s on) it measures, over `--duration`:

- samples: received = growth of each frame's newest stream index minus the samples lost, i.e. what
  reached the spectrograms, counted on the device's own sample counter. Expected = what the device
  produced over the same frames (rate x device-clock span), so received/expected is 100 % minus
  losses. The wall-clock span is printed beside it: the two differ only by the change of latency
  (wall clock - device time of a frame's newest sample, meaningful because the reference server's
  clock is this machine's), which shows whether the client kept up.
- CPU of the whole client process (openDAQ's native threads and the spectrograms included), in % of
  one core, and per thread group.
- memory: RSS growth, and growth of the bytes malloc has handed out (glibc). After a scheduling stall
  on a loaded machine glibc keeps the heap that held the backlog (RSS steps up, in-use does not): the
  second figure tells such a high-water mark from a leak.

Floors: 0 lost, < 20 MB growth over 60 s, < 30 % of one core. openDAQ's discovery must not leave the
machine, so the script re-runs itself in a private network namespace (unshare -rn) when needed.
"""

from __future__ import annotations

import argparse
import collections
import ctypes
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


class _MallInfo2(ctypes.Structure):
    _fields_ = [(name, ctypes.c_size_t) for name in (
        "arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks", "fordblks", "keepcost")]


def heap_in_use_mb() -> float | None:
    """Bytes malloc has handed out and not got back (glibc >= 2.33), or None elsewhere."""
    try:
        mallinfo2 = ctypes.CDLL(None).mallinfo2
    except (OSError, AttributeError):
        return None
    mallinfo2.restype = _MallInfo2
    info = mallinfo2()
    return (info.uordblks + info.hblkhd) / 1e6


def thread_cpu_s() -> dict[int, tuple[str, float]]:
    """CPU seconds of every thread of this process: native id -> (name, seconds)."""
    ticks = os.sysconf("SC_CLK_TCK")
    out = {}
    for task in Path("/proc/self/task").iterdir():
        try:
            fields = (task / "stat").read_text().rsplit(")", 1)[1].split()
            name = (task / "comm").read_text().strip()
        except OSError:  # the thread ended meanwhile
            continue
        out[int(task.name)] = (name, (int(fields[11]) + int(fields[12])) / ticks)
    return out


def thread_groups(before: dict[int, tuple[str, float]], after: dict[int, tuple[str, float]]) -> dict[str, float]:
    """CPU seconds per group: the cameras (their frame clock), the source's reader, the main loop, openDAQ's
    own threads."""
    import threading

    python_names = {t.native_id: t.name for t in threading.enumerate()}
    groups: collections.Counter[str] = collections.Counter()
    for tid, (comm, seconds) in after.items():
        name = python_names.get(tid)
        if name is None:
            group = "openDAQ native"
        elif name.startswith("spectrobot-frames-"):
            group = "cameras"
        elif name.startswith("spectrobot-"):
            group = "source reader"
        else:
            group = "main loop"
        groups[group] += seconds - before.get(tid, (comm, 0.0))[1]
    return dict(groups)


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
    from spectrobot_lerobot.sources import OpenDAQSourceConfig

    server = start_server(args.cameras, args.rate)
    cameras = [SpectrobotCamera(SpectrobotCameraConfig(
        source=OpenDAQSourceConfig(connection=f"daq.nd://127.0.0.1:{PORT}", channel=f"AI{i}", sample_rate=args.rate),
        n_fft=args.n_fft, db_min=-70, db_max=40)) for i in range(args.cameras)]
    try:
        for cam in cameras:
            cam.connect()
        period = 1 / 30
        run(cameras, WARMUP_S, period)
        start, wall0 = [c.frame_info for c in cameras], time.time()
        mem0, heap0, cpu0, threads0, t0 = rss_mb(), heap_in_use_mb(), cpu_s(), thread_cpu_s(), time.monotonic()
        run(cameras, args.duration, period)
        end, wall1 = [c.frame_info for c in cameras], time.time()
        mem1, heap1, cpu1, threads1, t1 = rss_mb(), heap_in_use_mb(), cpu_s(), thread_cpu_s(), time.monotonic()
        groups = thread_groups(threads0, threads1)
    finally:
        for cam in cameras:
            if cam.is_connected:
                cam.disconnect()
        server.terminate()
        server.wait(10)

    pairs = list(zip(start, end, strict=True))
    lost = sum(e.lost_samples - s.lost_samples for s, e in pairs)
    received = sum(e.newest_index - s.newest_index for s, e in pairs) - lost
    device_span = sum(e.device_time - s.device_time for s, e in pairs) / len(pairs)
    expected = sum(round((e.device_time - s.device_time) * args.rate) for s, e in pairs)
    wall_expected = args.cameras * args.rate * (wall1 - wall0)
    lag0 = 1e3 * (wall0 - max(s.device_time for s in start))  # ms, newest camera at each end
    lag1 = 1e3 * (wall1 - max(e.device_time for e in end))
    cpu_pct = 100 * (cpu1 - cpu0) / (t1 - t0)
    print(f"cameras {args.cameras} x {args.rate:g} S/s, n_fft {args.n_fft}, {t1 - t0:.1f} s measured "
          f"after a {WARMUP_S:g} s warm-up")
    print(f"samples received {received} / expected {expected} on the device clock "
          f"({100 * received / expected:.3f} %); lost samples {lost}")
    print(f"device clock advanced {device_span:.3f} s in {wall1 - wall0:.3f} s of wall clock "
          f"({100 * received / wall_expected:.2f} % of rate x wall time); latency {lag0:.0f} -> {lag1:.0f} ms")
    heap = f", malloc in use {heap1 - heap0:+.1f} MB" if heap0 is not None and heap1 is not None else ""
    print(f"memory growth {mem1 - mem0:+.1f} MB (rss {mem0:.1f} -> {mem1:.1f} MB{heap})")
    shares = ", ".join(f"{name} {100 * seconds / (t1 - t0):.1f}"
                       for name, seconds in sorted(groups.items(), key=lambda kv: -kv[1]))
    print(f"client CPU {cpu_pct:.1f} % of one core ({shares})")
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
