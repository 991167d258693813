"""Teensy backend figures: decoder throughput, a full-rate end-to-end run over a pty, connect/disconnect cycles.

    python benchmarks/bench_teensy.py [--seconds 60] [--decoder-mb 64] [--cycles 1000]

1. Decoder: MB/s of `FrameDecoder.feed` on a pre-generated stream of full-rate frames (8 channels x 64
   scans, 1054 bytes each), fed in 64 kB reads; floor 20 MB/s (20x the ADS8688's 1 MB/s).
2. End to end: the fake device (the firmware's portable C, built here with cc) streams 8 channels x
   62.5 kS/s = 500 kS/s aggregate for --seconds over a real pty; TeensySource reads it through
   pyserial and a consumer drains all 8 subscriptions. Reports samples lost (floor 0: device ring
   overflows, link losses and subscriber drops all count), the header check's rejected frames, and this
   process's CPU time as % of one core.
3. Cycles: --cycles camera connect / read_latest / disconnect cycles on one fake device (each opens the
   port, handshakes, streams, stops and closes): ms per cycle, and threads and open fds before and after.
The last line is "decoder <MB/s> MB/s, lost samples <n>, cycles <ms> ms, leaked threads <n> fds <n>".
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import threading
import time
import tty
from pathlib import Path

import numpy as np

from spectrobot_lerobot import SpectrobotCamera, SpectrobotCameraConfig
from spectrobot_lerobot.sources import TeensySourceConfig, acquire_source, release_source
from spectrobot_lerobot.sources import teensy_protocol as tp
from spectrobot_lerobot.sources.teensy import TeensySource

FIRMWARE = Path(__file__).resolve().parents[1] / "firmware" / "teensy41_ads8688"
sys.path.insert(0, str(FIRMWARE.parents[1] / "tests" / "teensy"))  # the fake device's build, shared with the tests
CHANNELS, RATE, SCANS = 8, 62_500.0, 64


def decoder_throughput(megabytes: float) -> float:
    rng = np.random.default_rng(0)
    codes = rng.integers(0, 65536, (SCANS, CHANNELS), dtype=np.uint16)
    frame_count = int(megabytes * 1e6 / (tp.HEADER_SIZE + codes.nbytes + tp.TRAILER_SIZE))
    stream = b"".join(tp.encode_data(codes, 0xFF, k * SCANS, k) for k in range(frame_count))
    chunks = [stream[i:i + 65536] for i in range(0, len(stream), 65536)]
    decoder = tp.FrameDecoder()
    start = time.perf_counter()
    frames = sum(len(decoder.feed(chunk)) for chunk in chunks)
    elapsed = time.perf_counter() - start
    assert frames == frame_count and decoder.stats.crc_errors == 0
    return len(stream) / elapsed / 1e6


def build_fake(out: Path) -> Path:
    """The tests' fake Teensy (tests/teensy/teensy_fakes.py: one build, its flags), with the firmware's own ring."""
    from teensy_fakes import build_fake_device, compiler

    cc = compiler()
    if cc is None:
        sys.exit("no C compiler (cc) to build the fake device")
    return build_fake_device(out, cc)


def plug(binary: Path, port: Path) -> tuple[subprocess.Popen, int]:
    """The fake device on a new pty behind the symlink `port`; returns the process and our slave fd."""
    master, slave = os.openpty()
    tty.setraw(slave)
    port.symlink_to(os.ttyname(slave))
    proc = subprocess.Popen([str(binary), "--fd", str(master)], pass_fds=(master,), stdout=subprocess.PIPE, text=True)
    os.close(master)
    return proc, slave


def unplug(proc: subprocess.Popen, slave: int) -> dict[str, str]:
    proc.terminate()
    device = dict(item.split("=") for item in proc.communicate(timeout=5)[0].split())
    os.close(slave)
    return device


def end_to_end(seconds: float, binary: Path, workdir: Path) -> dict[str, float]:
    port = workdir / "ttyBENCH"
    proc, slave = plug(binary, port)
    source = acquire_source(TeensySourceConfig(port=str(port), sample_rate=RATE).spec(), TeensySource)
    assert isinstance(source, TeensySource)
    try:
        subs = [source.subscribe(ch, {"range": 10.24}) for ch in range(CHANNELS)]
        received = [0] * CHANNELS
        gaps = 0
        ends: list[int | None] = [None] * CHANNELS
        cpu0, wall0 = time.process_time(), time.perf_counter()
        while time.perf_counter() - wall0 < seconds:
            for k, sub in enumerate(subs):
                for block in sub.read(timeout=0.005):
                    if ends[k] is not None and block.first_index != ends[k]:
                        gaps += block.first_index - ends[k]
                    ends[k] = block.end_index
                    received[k] += len(block.data)
        cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
        stats = source.stats
        dropped_by_subs = sum(sub.dropped_samples for sub in subs)
    finally:
        release_source(source)
        device = unplug(proc, slave)
    lost = stats["lost_samples"] * CHANNELS + dropped_by_subs
    return {"seconds": wall, "samples": sum(received), "rate": sum(received) / wall, "lost": lost,
            "gaps": gaps, "cpu_percent": 100.0 * cpu / wall, "crc_errors": stats["crc_errors"],
            "rejected_frames": stats["rejected_frames"], "device_overflows": stats["device_overflows"],
            "device_dropped_scans": int(device["dropped_scans"])}


def open_fds() -> int:
    return len(os.listdir("/proc/self/fd"))


def cycles(count: int, binary: Path, workdir: Path) -> dict[str, float]:
    """Camera connect / read_latest / disconnect, `count` times, on one device (200 kS/s, 240 fps, a small
    image: the camera's own waits for its first frames stay short)."""
    port = workdir / "ttyCYCLES"
    proc, slave = plug(binary, port)
    config = SpectrobotCameraConfig(source=TeensySourceConfig(port=str(port), sample_rate=200_000.0), n_fft=64,
                                    width=16, height=16, fps=240)
    cam = SpectrobotCamera(config)
    try:
        cam.connect()  # imports, the frame clock: not part of a cycle
        cam.disconnect()
        threads, fds = threading.active_count(), open_fds()
        start = time.perf_counter()
        for _ in range(count):
            cam.connect()
            cam.read_latest()
            cam.disconnect()
        elapsed = time.perf_counter() - start
        leaked_threads, leaked_fds = threading.active_count() - threads, open_fds() - fds
    finally:
        if cam.is_connected:
            cam.disconnect()
        device = unplug(proc, slave)
    return {"ms": 1e3 * elapsed / count, "threads": threads, "fds": fds, "leaked_threads": leaked_threads,
            "leaked_fds": leaked_fds, "streams": int(device["streams"])}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--decoder-mb", type=float, default=64.0)
    parser.add_argument("--cycles", type=int, default=1000)
    args = parser.parse_args()
    mbps = decoder_throughput(args.decoder_mb)
    print(f"decoder: {mbps:.1f} MB/s on {args.decoder_mb:g} MB of 8-channel frames (floor 20 MB/s)")
    with tempfile.TemporaryDirectory(prefix="bench-teensy-") as tmp:
        binary = build_fake(Path(tmp))
        r = end_to_end(args.seconds, binary, Path(tmp))
        c = cycles(args.cycles, binary, Path(tmp))
    print(f"end to end: {CHANNELS} ch x {RATE:g} S/s for {r['seconds']:.1f} s: {r['samples']:.0f} samples "
          f"({r['rate']:.0f} S/s), lost {r['lost']:.0f} (floor 0; index gaps seen {r['gaps']:.0f}, device overflows "
          f"{r['device_overflows']:.0f}, device dropped scans {r['device_dropped_scans']}, CRC errors "
          f"{r['crc_errors']:.0f}, rejected frames {r['rejected_frames']:.0f}), host CPU {r['cpu_percent']:.1f} % "
          "of one core")
    print(f"cycles: {args.cycles} camera connect/read/disconnect cycles (device streams {c['streams']}), "
          f"{c['ms']:.1f} ms each; threads {c['threads']} -> {c['threads'] + c['leaked_threads']}, open fds "
          f"{c['fds']} -> {c['fds'] + c['leaked_fds']}")
    print(f"decoder {mbps:.1f} MB/s, lost samples {r['lost']:.0f}, cycles {c['ms']:.1f} ms, leaked threads "
          f"{c['leaked_threads']} fds {c['leaked_fds']}")


if __name__ == "__main__":
    main()
