"""The raw sidecar: every received sample (at its index, gaps as gaps), every frame made and delivered,
readable with numpy and csv alone, and at most the last flush lost when the process is killed."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from spectrobot_lerobot import SpectrobotCamera, SpectrobotCameraConfig, frame_clock
from spectrobot_lerobot.replay import SessionRenderer, deliveries
from spectrobot_lerobot.sidecar import FLUSH_S, SidecarError, read_session, read_sessions
from spectrobot_lerobot.sim.world import drop_world, get_world
from spectrobot_lerobot.sim.world_source import SimWorldSourceConfig
from spectrobot_lerobot.sources.simulated import SimulatedSignal, SimulatedSourceConfig


def test_every_sample_frame_and_delivery_is_kept_and_replays_byte_for_byte(tmp_path):
    cam = SpectrobotCamera(SpectrobotCameraConfig(raw_dir=tmp_path, width=64))
    cam.connect()
    delivered = []
    try:
        for _ in range(20):
            delivered.append(cam.read())
        delivered.append(cam.read_latest())
    finally:
        cam.disconnect()
    (session,) = read_sessions(tmp_path)
    x, first = session.samples(0)
    np.testing.assert_array_equal(x, SimulatedSignal(0, 20_000).generate(0, first, len(x)))  # every sample
    assert session.gaps(0) == []
    assert [d["call"] for d in session.deliveries] == ["read"] * 20 + ["read_latest"]
    assert [f["frame"] for f in session.frames] == list(range(1, len(session.frames) + 1))
    renderer = SessionRenderer(session, session.config())
    for d, frame in zip(deliveries([session]), delivered, strict=True):
        np.testing.assert_array_equal(renderer.image(d.newest), frame)  # the delivered frames, made again
    meta = json.loads((session.folder / "meta.json").read_text())
    assert meta["channels"] == [{"name": "ch0", "unit": "g", "sample_rate": 20_000.0, "dtype": "float64", "scale": None,
                                 "offset": 0.0}]
    assert meta["config"]["source"]["type"] == "simulated" and meta["config"]["width"] == 64
    # plain numpy and csv read it: no need for this package
    with (session.folder / "ch0" / "chunks.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert sum(len(np.load(session.folder / "ch0" / r["chunk"])) for r in rows) == len(x)


def test_gaps_stay_gaps_and_are_listed(tmp_path):
    cam = SpectrobotCamera(SpectrobotCameraConfig(raw_dir=tmp_path, width=32))
    cam.connect()
    try:
        cam._sub.max_samples = 2_000
        frame_clock.leave(cam._fps, cam._tick)  # the consumer stalls: the subscription drops the oldest
        time.sleep(0.4)
        frame_clock.join(cam._fps, cam._tick)
        time.sleep(0.2)
        dropped = cam._sub.dropped_samples
    finally:
        cam.disconnect()
    (session,) = read_sessions(tmp_path)
    gaps = session.gaps(0)
    assert dropped > 0 and sum(n for _, n in gaps) == dropped
    x, first = session.samples(0)
    for start, n in gaps:
        assert np.isnan(x[start - first:start - first + n]).all()  # never filled
    known = ~np.isnan(x)
    truth = SimulatedSignal(0, 20_000).generate(0, first, len(x))
    np.testing.assert_array_equal(x[known], truth[known])


def test_the_sim_world_source_is_kept_too(tmp_path):
    world = get_world("sidecar-test")
    try:
        cam = SpectrobotCamera(SpectrobotCameraConfig(source=SimWorldSourceConfig(world="sidecar-test"),
                                                      raw_dir=tmp_path, width=32))
        cam.connect()
        for _ in range(5):
            cam.read()
        cam.disconnect()
    finally:
        drop_world("sidecar-test")
    (session,) = read_sessions(tmp_path)
    x, first = session.samples(0)
    # from the camera's first sample on, no gap: the source's reader keeps the world in step with the wall
    # clock from connect() on, and what it makes before the camera subscribes reaches no one (102 samples
    # once, on a loaded host), so the first kept sample is the first the camera had, not always 0
    assert len(x) >= cam.spectrogram.history and not np.isnan(x).any()
    shown = [f["newest_index_0"] for f in session.frames]  # each frame's newest sample: all of them kept
    assert first <= shown[0] + 1 - cam.spectrogram.history and shown[-1] < first + len(x) <= world.synth.index
    assert session.channels[0].name == "gripper"


KILLED = textwrap.dedent("""
    import sys, time
    from spectrobot_lerobot import SpectrobotCamera, SpectrobotCameraConfig
    cam = SpectrobotCamera(SpectrobotCameraConfig(raw_dir=sys.argv[1], width=32))
    cam.connect()
    print("streaming", flush=True)
    while True:
        cam.read()
""")


def test_a_killed_recording_loses_at_most_the_last_flush(tmp_path):
    proc = subprocess.Popen([sys.executable, "-c", KILLED, str(tmp_path)], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "streaming"
        time.sleep(2.0)
        killed_at = time.monotonic()
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(5)
    (session,) = read_sessions(tmp_path)  # every file is readable: no half-written chunk
    x, first = session.samples(0)
    assert not np.isnan(x).any()
    last_frame = session.frames[-1]
    assert killed_at - last_frame["host_monotonic"] < FLUSH_S + 0.5  # frames logged up to the last flush
    newest = last_frame["newest_index_0"]
    assert first + len(x) - 1 >= newest - 0.2 * 20_000  # the samples behind those frames are on disk
    assert all(p.suffix == ".npy" for p in Path(session.folder, "ch0").glob("chunk-*"))  # whole chunks only


def test_read_session_refuses_a_folder_that_is_no_sidecar(tmp_path):
    (tmp_path / "meta.json").write_text('{"format": "something/else"}')
    try:
        read_session(tmp_path)
    except SidecarError as exc:
        assert "not a spectrobot raw sidecar" in str(exc)
    else:
        raise AssertionError("accepted a foreign folder")


def test_a_three_channel_camera_keeps_each_channel_and_replays_its_rgb_frames_with_decimation(tmp_path):
    config = SpectrobotCameraConfig(raw_dir=tmp_path, width=48, channels=[0, 3, 5], decimate=2,
                                    source=SimulatedSourceConfig(sample_rate=40_000))
    cam = SpectrobotCamera(config)
    cam.connect()
    delivered = []
    try:
        for _ in range(10):
            delivered.append(cam.read())
    finally:
        cam.disconnect()
    (session,) = read_sessions(tmp_path)
    for k, channel in enumerate([0, 3, 5]):  # one ch<k> per image plane, each sample its channel's
        x, first = session.samples(k)
        np.testing.assert_array_equal(x, SimulatedSignal(0, 40_000).generate(channel, first, len(x)))
    renderer = SessionRenderer(session, session.config())
    assert session.config().channels == [0, 3, 5] and session.config().decimate == 2
    planes_differ = False
    for d, frame in zip(deliveries([session]), delivered, strict=True):
        np.testing.assert_array_equal(renderer.image(d.newest), frame)  # R, G, B made again, decimated
        planes_differ |= not np.array_equal(frame[..., 0], frame[..., 1])
    assert planes_differ  # three channels, not one copied


# ---- a sidecar that cannot hurt the recording ----------------------------------------------------
def blocks_of(start: int, n: int, size: int = 2_000, rate: float = 20_000.0) -> list:
    from spectrobot_lerobot.sources.base import SampleBlock

    return [SampleBlock(np.full(size, float(i)), i, i / rate, rate) for i in range(start, start + n * size, size)]


def writer_gaps(folder: Path) -> list[tuple[int, int, str]]:
    with (folder / "ch0" / "gaps.csv").open() as f:
        return [(int(r["first_missing_index"]), int(r["count"]), r["cause"]) for r in csv.DictReader(f)]


def test_a_slow_disk_costs_counted_samples_never_memory(tmp_path, monkeypatch, caplog):
    from spectrobot_lerobot import sidecar

    real_add = sidecar._ChannelWriter.add

    def slow_add(self, blocks):  # a disk at a fifth of the data rate: 0.1 s of data takes 0.5 s
        time.sleep(0.5 * sum(len(b.data) for b in blocks) / 20_000)
        real_add(self, blocks)

    monkeypatch.setattr(sidecar._ChannelWriter, "add", slow_add)
    rec = sidecar.RawRecorder(tmp_path, "cam", SpectrobotCameraConfig(), [sidecar.RawChannel("ch0", "g", 20_000.0)],
                              queue_s=0.5)
    peak = 0
    with caplog.at_level("WARNING", logger="spectrobot_lerobot.sidecar"):
        for block in blocks_of(0, 30):  # 3 s of data, offered at 10 x real time
            rec.blocks(0, [block])
            peak = max(peak, rec._queued_samples)
            time.sleep(0.01)
        t0 = time.monotonic()
        rec.close()
        closing = time.monotonic() - t0
    assert peak <= 0.5 * 20_000  # the bound, in seconds of data
    assert closing < 2 * sidecar.CLOSE_S + 0.7 and not rec._thread.is_alive()  # joined, in bounded time
    (session,) = read_sessions(tmp_path)
    x, first = session.samples(0)
    kept = int((~np.isnan(x)).sum())
    gaps = writer_gaps(session.folder)
    assert rec.dropped_samples > 0 and {c for *_, c in gaps} == {"writer"}
    assert sum(n for _, n, _ in gaps) == rec.dropped_samples  # every dropped sample is in gaps.csv
    assert first == 0 and kept + rec.dropped_samples == 60_000  # kept or counted: nothing unaccounted
    for start, n, _ in gaps:
        assert np.isnan(x[start:start + n]).all()
    np.testing.assert_array_equal(x[~np.isnan(x)] % 2_000, 0)  # each kept block at its own index
    behind = [r for r in caplog.records if "is 0.5 s of data behind" in r.getMessage()]
    totals = [r for r in caplog.records if f"could not keep {rec.dropped_samples} samples" in r.getMessage()]
    assert len(behind) == 1 and len(totals) == 1  # logged once while recording, the count once at the end


def test_a_first_read_larger_than_the_bound_does_not_make_the_next_reads_drop(tmp_path, monkeypatch):
    """A connect's first read (the history backfill and what came while the camera connected: 5.6 s of a
    simulated world in a loaded lerobot-record) is not the writer falling behind: the bound counts from after
    it, per channel, so the reads that follow are kept until QUEUE_S of them wait, and then dropped as ever."""
    import threading

    from spectrobot_lerobot import sidecar

    real_add, release = sidecar._ChannelWriter.add, threading.Event()

    def held_add(self, blocks):  # the writer is busy with the backfill until the test has offered its reads
        release.wait(10)
        real_add(self, blocks)

    monkeypatch.setattr(sidecar._ChannelWriter, "add", held_add)
    rec = sidecar.RawRecorder(tmp_path, "cam", SpectrobotCameraConfig(), [sidecar.RawChannel("ch0", "g", 20_000.0)],
                              queue_s=0.5)  # the bound: 10,000 samples
    try:
        rec.blocks(0, blocks_of(0, 20))  # 2 s in one read: four times the bound
        for block in blocks_of(40_000, 10, size=1_000):  # then the bound's worth, read by read
            rec.blocks(0, [block])
        assert rec.dropped_samples == 0
        for block in blocks_of(50_000, 3, size=1_000):  # beyond it: the writer is behind now
            rec.blocks(0, [block])
        assert rec.dropped_samples == 3_000
    finally:
        release.set()
        rec.close()
    (session,) = read_sessions(tmp_path)
    x, first = session.samples(0)
    assert first == 0 and len(x) == 50_000 and not np.isnan(x).any()  # every kept sample, at its index
    assert writer_gaps(session.folder) == [(50_000, 3_000, "writer")]  # and the dropped ones listed


def test_a_dead_writer_makes_the_next_read_raise_naming_the_cause_and_the_folder(tmp_path, monkeypatch):
    from spectrobot_lerobot import sidecar

    def full_disk(self):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(sidecar._ChannelWriter, "flush", full_disk)
    cam = SpectrobotCamera(SpectrobotCameraConfig(raw_dir=tmp_path, width=32))
    cam.connect()
    try:
        deadline = time.monotonic() + 5
        with pytest.raises(SidecarError) as raised:
            while time.monotonic() < deadline:
                cam.read()
        message = str(raised.value)
        assert "No space left on device" in message and str(tmp_path) in message
        with pytest.raises(SidecarError):
            cam.read_latest()  # and every read after it
        raw = cam._raw
    finally:
        cam.disconnect()
    assert not raw._thread.is_alive()  # the failed last flush did not escape the thread, and it was joined
    assert not [t for t in __import__("threading").enumerate() if t.name.startswith("spectrobot-raw")]


def test_chunks_carry_checksums_and_a_changed_chunk_is_refused_naming_it(tmp_path):
    cam = SpectrobotCamera(SpectrobotCameraConfig(raw_dir=tmp_path, width=32))
    cam.connect()
    try:
        for _ in range(20):
            cam.read()
    finally:
        cam.disconnect()
    (session,) = read_sessions(tmp_path)
    assert session.meta["format"] == "spectrobot-raw/2"
    chunks = session.chunks(0)
    assert chunks and all(len(c.crc32) == 8 for c in chunks)
    session.samples(0)  # verifies every chunk
    x = np.load(chunks[0].path)
    x[:500] += 1e-9
    np.save(chunks[0].path, x)
    with pytest.raises(SidecarError, match=r"chunk-000000.npy: its samples changed after recording"):
        session.samples(0)


def test_samples_are_kept_in_the_devices_own_type_and_convert_back_exactly(tmp_path):
    from spectrobot_lerobot.sidecar import RawChannel, RawRecorder
    from spectrobot_lerobot.sources import teensy_protocol as tp
    from spectrobot_lerobot.sources.base import SampleBlock

    rng = np.random.default_rng(3)
    code = tp.range_code(10.24, False)  # +-10.24 V bipolar, as the Teensy converts its codes
    span, bipolar = tp.RANGES[code]
    codes = rng.integers(0, 65536, 40_000).astype(np.uint16)
    volts = tp.codes_to_volts(codes, code)
    pcm = rng.uniform(-1, 1, 40_000).astype(np.float32)
    full_scale = 1.7  # the sound card source: float32 times full_scale_v, in float64
    sound = pcm.astype(np.float64)
    sound *= full_scale
    odd = volts + 1e-7  # not codes: kept as float64, exactly
    channels = [RawChannel("AIN0", "V", 20_000.0, "uint16", span / 65536.0, 32768.0 if bipolar else 0.0),
                RawChannel("in0", "V", 20_000.0, "float32", full_scale), RawChannel("AIN1", "V", 20_000.0, "uint16",
                                                                               span / 65536.0, 32768.0)]
    rec = RawRecorder(tmp_path, "cam", SpectrobotCameraConfig(), channels)
    for k, x in enumerate((volts, sound, odd)):
        rec.blocks(k, [SampleBlock(x[i:i + 4000], i, i / 20_000, 20_000.0) for i in range(0, len(x), 4000)])
    rec.close()
    (session,) = read_sessions(tmp_path)
    for k, (x, dtype) in enumerate(((volts, np.uint16), (sound, np.float32), (odd, np.float64))):
        chunk = session.chunks(k)[0]
        assert np.load(chunk.path).dtype == dtype  # two bytes a Teensy sample, four a sound card's
        kept, first = session.samples(k)
        assert first == 0
        np.testing.assert_array_equal(kept, x)  # bit for bit the float64 the source delivered
