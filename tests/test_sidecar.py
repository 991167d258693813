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

from spectrobot_lerobot import SpectrobotCamera, SpectrobotCameraConfig, frame_clock
from spectrobot_lerobot.replay import SessionRenderer, deliveries
from spectrobot_lerobot.sidecar import FLUSH_S, read_session, read_sessions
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
        cam.read_latest()
    finally:
        cam.disconnect()
    (session,) = read_sessions(tmp_path)
    x, first = session.samples(0)
    np.testing.assert_array_equal(x, SimulatedSignal(0, 20_000).generate(0, first, len(x)))  # every sample
    assert session.gaps(0) == []
    assert [d["call"] for d in session.deliveries] == ["read"] * 20 + ["read_latest"]
    assert [f["frame"] for f in session.frames] == list(range(1, len(session.frames) + 1))
    renderer = SessionRenderer(session, session.config())
    for d, frame in zip(deliveries([session]), delivered, strict=False):
        np.testing.assert_array_equal(renderer.image(d.newest), frame)  # the delivered frames, made again
    meta = json.loads((session.folder / "meta.json").read_text())
    assert meta["channels"] == [{"name": "ch0", "unit": "g", "sample_rate": 20_000.0}]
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
    assert first == 0 and len(x) >= cam.spectrogram.history and not np.isnan(x).any()
    assert session.channels[0].name == "gripper" and world.synth.index >= len(x)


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
    except ValueError as exc:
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
