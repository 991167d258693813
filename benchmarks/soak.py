"""Soak: 8 openDAQ cameras x 200 kS/s whose server is killed and restarted every 60 s, plus a Teensy camera
over a pty that corrupts 1 % of its data bytes, for 10 minutes.

    .venv/bin/python benchmarks/soak.py [--duration 600] [--kill-every 60] [--outage 1.0] [--corrupt 0.01]

openDAQ: `tests/opendaq/server.py` (the reference device, 8 channels at --rate) on 127.0.0.1; 8 cameras
on AI0..AI7 of one shared connection, read by a loop at 30 fps as LeRobot would. Every --kill-every s the
server gets SIGKILL, stays down --outage s and is started again. Per outage it prints: how long each
camera took to raise SourceLostError, how long after the restart its frames resumed (floor: 2 s), and
its lost samples next to the gap of the device's own clock over the outage (seen by a second subscriber
on each signal that checks every block: index gap and tick gap must agree, and equal the camera's
count). Outside the outages nothing may be lost.

Teensy: the fake device (the firmware's portable C, tests/teensy) streams one channel at 20 kS/s into a
pty; a relay process (this script, `relay` mode) passes it on to a second pty, flipping one bit in each
byte of a data frame with probability --corrupt, and reports every frame it spoiled. The camera on the
second pty must count as lost exactly the samples of the spoiled frames plus any the device itself
dropped (its ring overflowing), window by window.

Process health, sampled just before every outage (so no reconnection is in flight): RSS and malloc's
in-use bytes (growth after the warm-up: floor 20 MB), Python and native threads and fds (flat). The
last line is "soak: PASS" or "soak: FAIL (<what>)". openDAQ's mDNS must not leave the machine, so the
script re-runs itself in a private network namespace when needed.
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import os
import select
import subprocess
import sys
import tempfile
import threading
import time
import tty
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from bench_opendaq import heap_in_use_mb, private_netns, reexec_in_netns, rss_mb

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "opendaq"))
sys.path.insert(0, str(ROOT / "tests" / "teensy"))

PORT = 7450
TEENSY_RATE = 20_000.0
RESUME_FLOOR_S = 2.0
MEMORY_FLOOR_MB = 20.0


# ---- the corrupting relay (a child process: its work and its fds stay out of the measured process) -----
def relay(device_port: str, host_link: str, probability: float, seed: int) -> None:
    """Bytes from the device's pty to a new pty at `host_link`, data frames corrupted; commands pass as they
    are. Prints "C <first_index> <scans>" per spoiled data frame and "D <first_index> <scans>" per gap the
    device itself left in its scan index."""
    from spectrobot_lerobot.sources import teensy_protocol as tp

    rng = np.random.default_rng(seed)
    device = os.open(device_port, os.O_RDWR | os.O_NOCTTY)
    tty.setraw(device)
    master, slave = os.openpty()
    tty.setraw(slave)
    Path(host_link).unlink(missing_ok=True)
    Path(host_link).symlink_to(os.ttyname(slave))
    print("READY", flush=True)
    pending = bytearray()
    next_index: int | None = None
    while True:
        readable, _, _ = select.select([device, master], [], [], 1.0)
        if master in readable:
            with contextlib.suppress(OSError):  # no host on the port yet
                os.write(device, os.read(master, 65536))  # the host's commands, untouched
        if device not in readable:
            continue
        try:
            chunk = os.read(device, 65536)
        except OSError:  # the device closed its end
            return
        if not chunk:
            return
        pending += chunk
        out = bytearray()
        while len(pending) >= tp.HEADER_SIZE:
            if pending[:4] != tp.SYNC:  # not at a frame start (never on a clean link): pass a byte on
                out.append(pending.pop(0))
                continue
            _, _, msg_type, _, _, first, _, count, length, _ = tp.HEADER.unpack_from(pending, 0)
            total = tp.HEADER_SIZE + length + tp.TRAILER_SIZE
            if len(pending) < total:
                break
            frame = np.frombuffer(bytes(pending[:total]), dtype=np.uint8).copy()
            del pending[:total]
            if msg_type == tp.DATA and count:
                scans = length // (2 * count)
                if next_index is not None and first > next_index:
                    print(f"D {next_index} {first - next_index}", flush=True)
                next_index = first + scans
                hit = rng.random(total) < probability
                if hit.any():
                    frame[hit] ^= (1 << rng.integers(0, 8, int(hit.sum()))).astype(np.uint8)
                    print(f"C {first} {scans}", flush=True)
            out += frame.tobytes()
        with contextlib.suppress(OSError):
            os.write(master, out)


# ---- the Teensy side -------------------------------------------------------------------------------------
def build_fake_device(out: Path) -> Path:
    """The tests' fake Teensy (tests/teensy/teensy_fakes.py), with the firmware's own ring."""
    from teensy_fakes import build_fake_device as build
    from teensy_fakes import compiler

    cc = compiler()
    if cc is None:
        raise SystemExit("no C compiler (cc) to build the fake Teensy")
    return build(out, cc)


@dataclass
class TeensyLink:
    """The fake device, the relay and what the relay reported."""

    device: object
    relay: subprocess.Popen[str]
    port: str
    spoiled: list[tuple[int, int]] = field(default_factory=list)  # (first_index, scans) of corrupted frames
    device_gaps: list[tuple[int, int]] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def pump(self) -> None:
        assert self.relay.stdout is not None
        for line in self.relay.stdout:
            kind, first, scans = line.split()
            with self.lock:
                (self.spoiled if kind == "C" else self.device_gaps).append((int(first), int(scans)))

    def window(self, camera: object, since: tuple[int, int, int]) -> tuple[tuple[int, int, int, int], tuple]:
        """(lost, spoiled, device-dropped, frames) of the camera since the mark `since` (newest index, lost,
        frame), and the new mark. Frames that start between two marks' newest samples are that window's."""
        info = camera.frame_info  # type: ignore[attr-defined]
        after, before = since[0], info.newest_index
        with self.lock:
            spoiled = sum(n for first, n in self.spoiled if after < first < before)
            dropped = sum(n for first, n in self.device_gaps if after < first < before)
            # only the frames after this window are still needed: the soak's own records stay bounded
            self.spoiled = [(first, n) for first, n in self.spoiled if first >= before]
            self.device_gaps = [(first, n) for first, n in self.device_gaps if first >= before]
        return ((info.lost_samples - since[1], spoiled, dropped, info.frame - since[2]),
                (info.newest_index, info.lost_samples, info.frame))


def start_teensy(workdir: Path, probability: float) -> TeensyLink:
    from teensy_fakes import FakeDevice

    device = FakeDevice(build_fake_device(workdir), str(workdir / "ttyFAKE")).plug()
    port = str(workdir / "ttyRELAY")
    process = subprocess.Popen([sys.executable, __file__, "relay", device.port, port, str(probability)],
                               stdout=subprocess.PIPE, text=True)
    assert process.stdout is not None
    if process.stdout.readline().strip() != "READY":
        raise SystemExit("the relay did not start")
    link = TeensyLink(device, process, port)
    threading.Thread(target=link.pump, name="soak-relay-pump", daemon=True).start()
    return link


# ---- the openDAQ side ------------------------------------------------------------------------------------
@dataclass
class Gaps:
    """Per signal, what a second subscriber saw: samples missing by the stream index and by the ticks."""

    by_index: int = 0
    worst: float = 0.0  # the largest difference of one index gap from the tick gap, in samples
    last: object = None


class Monitor:
    """One extra subscriber per camera signal, keeping gap counts only (bounded)."""

    def __init__(self, cameras: list, rate: float) -> None:
        from spectrobot_lerobot.sources import acquire_source
        from spectrobot_lerobot.sources.opendaq import OpenDAQSource

        self.rate = rate
        self.source = acquire_source(cameras[0].spec, OpenDAQSource)
        self.subs = [self.source.subscribe(c.channel, c.channel_options, max_seconds=30.0) for c in cameras]
        self.gaps = [Gaps() for _ in cameras]
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, name="soak-monitor", daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while not self.stop.is_set():
            for sub, gaps in zip(self.subs, self.gaps, strict=True):
                try:
                    blocks = sub.read()
                except Exception:  # the outage, reported to every subscriber
                    continue
                with self.lock:
                    for block in blocks:
                        a = gaps.last
                        if a is not None:  # a clock restarted out of phase: the index takes the nearest sample
                            gap = block.first_index - a.end_index
                            gaps.by_index += gap
                            clock = (block.device_time - a.device_time) * self.rate - len(a.data)
                            gaps.worst = max(gaps.worst, abs(gap - clock))
                        gaps.last = block
            self.stop.wait(0.02)

    def snapshot(self) -> list[tuple[int, float]]:
        with self.lock:
            return [(g.by_index, g.worst) for g in self.gaps]

    def close(self) -> None:
        from spectrobot_lerobot.sources import release_source

        self.stop.set()
        self.thread.join(2.0)
        for sub in self.subs:
            self.source.unsubscribe(sub)
        release_source(self.source)


@dataclass
class Outage:
    number: int
    killed: float
    restarted: float = 0.0
    noticed: dict[int, float] = field(default_factory=dict)  # camera -> s from the kill to its first error
    resumed: dict[int, float] = field(default_factory=dict)  # camera -> s from the restart to a new frame
    frames: list[int] = field(default_factory=list)  # each camera's newest frame number at the kill
    lost_before: list[int] = field(default_factory=list)
    gaps_before: list[tuple[int, float]] = field(default_factory=list)
    lost_total: int = 0  # over all cameras


@dataclass
class Health:
    t: float
    rss: float
    heap: float | None
    threads: int
    natives: int
    fds: int


def health(t: float) -> Health:
    return Health(t, rss_mb(), heap_in_use_mb(), threading.active_count(), len(os.listdir("/proc/self/task")),
                  len(os.listdir("/proc/self/fd")))


# ---- the run ---------------------------------------------------------------------------------------------
def soak(args: argparse.Namespace, workdir: Path) -> list[str]:
    from opendaq_server import OpenDAQServer

    from spectrobot_lerobot import SpectrobotCamera, SpectrobotCameraConfig
    from spectrobot_lerobot.sources import OpenDAQSourceConfig, TeensySourceConfig

    failures: list[str] = []
    server = OpenDAQServer(PORT, "--channels", str(args.cameras), "--rate", str(args.rate), "--frequency", "5000",
                           "--amplitude", "0.5", "--noise", "0.05").start()
    link = start_teensy(workdir, args.corrupt)
    cams = [SpectrobotCamera(SpectrobotCameraConfig(
        source=OpenDAQSourceConfig(connection=server.connection, channel=f"AI{i}", sample_rate=args.rate),
        n_fft=512, db_min=-70, db_max=40)) for i in range(args.cameras)]
    teensy = SpectrobotCamera(SpectrobotCameraConfig(
        source=TeensySourceConfig(port=link.port, channel=0, sample_rate=TEENSY_RATE), n_fft=512))
    monitor = None
    outages: list[Outage] = []
    samples: list[Health] = []
    teensy_windows: list[tuple[int, int, int, int]] = []  # (counted, spoiled, device-dropped, frames)
    try:
        for cam in cams:
            cam.connect()
        teensy.connect()
        monitor = Monitor(cams, args.rate)
        t0 = time.monotonic()
        schedule = [k * args.kill_every for k in range(1, int(args.duration // args.kill_every) + 1)
                    if k * args.kill_every + RESUME_FLOOR_S + 5 < args.duration]
        checkpoints = [min(args.warmup, schedule[0] / 2 if schedule else args.warmup), *schedule, args.duration]
        teensy_mark = (teensy.frame_info.newest_index, teensy.frame_info.lost_samples, teensy.frame_info.frame)
        current: Outage | None = None
        period = 1 / 30
        next_tick = time.monotonic()
        while (now := time.monotonic() - t0) < args.duration:
            if checkpoints and now >= checkpoints[0]:
                checkpoints.pop(0)
                samples.append(health(now))
                window, teensy_mark = link.window(teensy, teensy_mark)
                teensy_windows.append(window)
            if schedule and now >= schedule[0] and current is None:
                schedule.pop(0)
                current = Outage(len(outages) + 1, time.monotonic(), frames=[c.frame_info.frame for c in cams],
                                 lost_before=[c.frame_info.lost_samples for c in cams], gaps_before=monitor.snapshot())
                server.kill()
            if current is not None and not current.restarted and time.monotonic() - current.killed >= args.outage:
                # from this thread: the server dies with the thread that started it (PR_SET_PDEATHSIG)
                server.start()
                current.restarted = time.monotonic()
            for i, cam in enumerate(cams):
                try:
                    cam.read_latest(max_age_ms=5000)  # generous: a shared 2-core machine stalls at times
                    if current is not None and current.restarted and i not in current.resumed \
                            and cam.frame_info.frame > current.frames[i]:
                        current.resumed[i] = time.monotonic() - current.restarted
                except Exception:
                    if current is not None and i not in current.noticed:
                        current.noticed[i] = time.monotonic() - current.killed
            try:
                teensy.read_latest(max_age_ms=5000)
            except Exception as exc:
                failures.append(f"teensy camera: {type(exc).__name__}: {exc}")
            if current is not None and current.restarted and (
                    len(current.resumed) == len(cams) or time.monotonic() - current.restarted > 10):
                time.sleep(0.5)  # let the first resumed blocks reach the monitor too
                failures += report_outage(current, cams, monitor, args.rate)
                outages.append(current)
                current = None
            next_tick += period
            time.sleep(max(0.0, next_tick - time.monotonic()))
        samples.append(health(time.monotonic() - t0))
        teensy_windows.append(link.window(teensy, teensy_mark)[0])
        lost_total = sum(c.frame_info.lost_samples for c in cams)
        failures += report_rest(lost_total, outages, samples, teensy_windows)
        print(f"RSS after malloc_trim(0) at the end: {trimmed_rss_mb():.1f} MB (what glibc kept free, given back)")
    finally:
        if monitor is not None:
            monitor.close()
        for cam in [*cams, teensy]:
            if cam.is_connected:
                cam.disconnect()
        server.stop()
        link.relay.kill()
        link.relay.wait(5)
        summary = link.device.unplug()
        print(f"fake Teensy: {summary}")
    return failures


def report_outage(outage: Outage, cams: list, monitor: Monitor, rate: float) -> list[str]:
    failures = []
    gaps = monitor.snapshot()
    lost = [c.frame_info.lost_samples - b for c, b in zip(cams, outage.lost_before, strict=True)]
    by_index = [g[0] - b[0] for g, b in zip(gaps, outage.gaps_before, strict=True)]
    off_clock = max(g[1] for g in gaps)
    outage.lost_total = sum(lost)
    noticed = sorted(outage.noticed.values())
    resumed = sorted(outage.resumed.values())
    equal = sum(a == b for a, b in zip(lost, by_index, strict=True)) if off_clock <= 0.51 else 0
    down = outage.restarted - outage.killed
    print(f"outage {outage.number}: server killed, back up {down:.2f} s later; noticed by {len(noticed)}/{len(cams)} "
          f"cameras in {fmt_range(noticed, 1e3, 'ms')}; frames resumed {fmt_range(resumed, 1, 's')} after the restart "
          f"({sum(r < RESUME_FLOOR_S for r in resumed)}/{len(cams)} within {RESUME_FLOOR_S:g} s); lost per camera "
          f"{fmt_range(sorted(lost), 1, '')} = {fmt_range(sorted(lost), 1 / rate, 's')} of samples; equal to the "
          f"device-clock gap on {equal}/{len(cams)} (to {off_clock:.3f} samples)")
    if len(noticed) < len(cams) or max(noticed, default=9) >= 1.0:
        failures.append(f"outage {outage.number}: not every camera raised within 1 s")
    if len(resumed) < len(cams) or max(resumed, default=9) >= RESUME_FLOOR_S:
        failures.append(f"outage {outage.number}: frames did not resume within {RESUME_FLOOR_S:g} s on every camera")
    if equal < len(cams):
        failures.append(f"outage {outage.number}: lost {lost} != index gaps {by_index} or a gap off the device "
                        f"clock's by {off_clock:.3f} samples")
    return failures


def report_rest(lost_total: int, outages: list[Outage], samples: list[Health],
                teensy_windows: list[tuple[int, int, int, int]]) -> list[str]:
    failures = []
    in_outages = sum(o.lost_total for o in outages)
    print(f"openDAQ: {len(outages)} outages, {lost_total} samples lost in all, {in_outages} of them in the outages; "
          f"lost outside the outages: {lost_total - in_outages} (floor 0)")
    if lost_total != in_outages:
        failures.append(f"{lost_total - in_outages} openDAQ samples lost outside the outages")
    for k, (counted, spoiled, dropped, frames) in enumerate(teensy_windows):
        print(f"teensy window {k}: {frames} frames; lost {counted} = {spoiled} in spoiled frames + {dropped} "
              f"dropped by the device: {'equal' if counted == spoiled + dropped else 'DIFFERENT'}")
        if counted != spoiled + dropped:
            failures.append(f"teensy window {k}: lost {counted} != injected {spoiled} + device {dropped}")
    warm, end = samples[0], samples[-1]
    heap = (f", malloc in use {end.heap - warm.heap:+.1f} MB" if warm.heap is not None and end.heap is not None
            else "")
    print(f"memory after the {warm.t:.0f} s warm-up: RSS {warm.rss:.1f} -> {end.rss:.1f} MB "
          f"({end.rss - warm.rss:+.1f} MB{heap}; floor {MEMORY_FLOOR_MB:g} MB); RSS at each check: "
          + " ".join(f"{s.rss:.0f}" for s in samples))
    if end.rss - warm.rss >= MEMORY_FLOOR_MB:
        failures.append(f"RSS grew {end.rss - warm.rss:.1f} MB")
    for name in ("threads", "natives", "fds"):
        values = [getattr(s, name) for s in samples]
        label = {"threads": "Python threads", "natives": "native threads", "fds": "fds"}[name]
        flat = "flat" if len(set(values)) == 1 else "NOT flat"
        print(f"{label} at each check: {' '.join(map(str, values))} ({flat})")
        if len(set(values)) != 1:
            failures.append(f"{label} not flat: {values}")
    return failures


def trimmed_rss_mb() -> float:
    """RSS once glibc has returned the free memory it keeps in its arenas (a diagnostic, run last)."""
    ctypes.CDLL(None).malloc_trim(0)
    return rss_mb()


def fmt_range(values: list[float], scale: float, unit: str) -> str:
    if not values:
        return "-"
    lo, hi = values[0] * scale, values[-1] * scale
    number = (lambda v: f"{v:,.0f}") if unit in ("", "ms") else (lambda v: f"{v:.2f}")
    text = number(lo) if number(lo) == number(hi) else f"{number(lo)}-{number(hi)}"
    return f"{text} {unit}".strip()


def main() -> int:
    if len(sys.argv) > 1 and sys.argv[1] == "relay":
        relay(sys.argv[2], sys.argv[3], float(sys.argv[4]), seed=int(sys.argv[5]) if len(sys.argv) > 5 else 1)
        return 0
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=600.0, help="seconds")
    p.add_argument("--kill-every", type=float, default=60.0, help="seconds between server kills")
    p.add_argument("--outage", type=float, default=1.0, help="seconds the server stays down")
    p.add_argument("--cameras", type=int, default=8)
    p.add_argument("--rate", type=float, default=200_000.0, help="openDAQ S/s per camera")
    p.add_argument("--corrupt", type=float, default=0.01, help="share of the Teensy's data bytes corrupted")
    p.add_argument("--warmup", type=float, default=30.0, help="seconds before the memory baseline")
    args = p.parse_args()
    if not private_netns():
        reexec_in_netns()
    print(f"soak: {args.cameras} openDAQ cameras x {args.rate:g} S/s, server killed every {args.kill_every:g} s "
          f"for {args.outage:g} s; 1 Teensy camera x {TEENSY_RATE:g} S/s with {args.corrupt:.1%} of its data bytes "
          f"corrupted; {args.duration:g} s")
    with tempfile.TemporaryDirectory(prefix="spectrobot-soak-") as tmp:
        failures = soak(args, Path(tmp))
    print("soak: PASS" if not failures else f"soak: FAIL ({'; '.join(failures)})")
    return 0 if not failures else 1


if __name__ == "__main__":
    sys.exit(main())
