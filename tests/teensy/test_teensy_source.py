"""TeensySource against the fake device (the firmware's portable C) on a real pty, read through pyserial.

What goes right: handshake, exact volts, shared ports, channel sets, find/probe, the typed config. What
goes wrong (every fault, with its exact outcome) is the fault matrix, tests/faults/test_faults_teensy.py.
"""

from __future__ import annotations

import concurrent.futures
import re
import subprocess
import sys
import time

import numpy as np
import pytest
from teensy_fakes import FakeDevice, assert_exact, collect, indices

from spectrobot_lerobot.camera import found_camera
from spectrobot_lerobot.config import camera_config
from spectrobot_lerobot.errors import SourceConfigError
from spectrobot_lerobot.sources import (
    SourceSpec,
    TeensySourceConfig,
    acquire_source,
    release_source,
)
from spectrobot_lerobot.sources import teensy_protocol as tp
from spectrobot_lerobot.sources.teensy import TeensySource

pytestmark = pytest.mark.timeout(30)

RATE = 20_000.0
SCANS_PER_FRAME = 40  # the device's choice at 20 kS/s: 2 ms of scans
BIPOLAR_10V, UNIPOLAR_5V = 0x00, 0x06


def spec(port: str, rate: float = RATE) -> SourceSpec:
    return TeensySourceConfig(port=port, sample_rate=rate).spec()


def open_teensy(source_spec: SourceSpec) -> TeensySource:
    source = acquire_source(source_spec, TeensySource)
    assert isinstance(source, TeensySource)
    return source


def test_handshake_exact_volts_and_rate(fake: FakeDevice):
    fake.plug()
    source = open_teensy(spec(fake.port))
    try:
        assert isinstance(source, TeensySource)
        assert source.hello is not None and source.hello.adc_model == "ADS8688 (fake)"
        assert source.hello.protocol_version == tp.PROTOCOL_VERSION
        sub = source.subscribe(1, {"range": 10.24, "unipolar": False})
        assert sub.sample_rate == RATE and sub.unit == "V" and sub.channel.name == "AIN1"
        blocks = collect(sub, 4_000)
        assert blocks[0].first_index == 0 and blocks[0].device_time == 0.0
        assert np.all(np.diff(indices(blocks)) == 1)
        assert_exact(blocks, 1, BIPOLAR_10V)
        assert blocks[1].device_time == blocks[1].first_index / RATE
        stats = source.stats
        assert stats["lost_samples"] == stats["crc_errors"] == stats["resyncs"] == stats["device_overflows"] == 0
    finally:
        release_source(source)


def test_bipolar_and_unipolar_scaling():
    codes = np.array([0, 32768, 65535], dtype=np.uint16)
    np.testing.assert_array_equal(tp.codes_to_volts(codes, 0x00), [-10.24, 0.0, 32767 * 20.48 / 65536])
    np.testing.assert_array_equal(tp.codes_to_volts(codes, 0x02), [-2.56, 0.0, 32767 * 5.12 / 65536])
    np.testing.assert_array_equal(tp.codes_to_volts(codes, 0x06), [0.0, 2.56, 65535 * 5.12 / 65536])
    assert tp.range_code(10.24, False) == 0x00 and tp.range_code(5.12, False) == 0x01
    assert tp.range_code(2.56, False) == 0x02 and tp.range_code(10.24, True) == 0x05
    assert tp.range_code(5.12, True) == 0x06 and tp.range_code(2.56, True) is None


def test_two_cameras_share_one_port_with_their_own_ranges(fake: FakeDevice):
    fake.plug()
    first = open_teensy(spec(fake.port))
    second = open_teensy(spec(fake.port))
    try:
        assert first is second
        a = first.subscribe("ch1", {"range": 10.24})
        before = collect(a, 2_000)
        b = second.subscribe("AIN5", {"range": 5.12, "unipolar": True})  # STOP, CONFIG 1+5, START
        offset = first.stats["stream_start_index"]  # the first stream's end index, from its STOP reply
        assert offset >= before[-1].end_index
        after_b = collect(b, offset + 2_000)
        all_a = before + collect(a, offset + 2_000)
        np.testing.assert_array_equal(indices(all_a), np.arange(all_a[-1].end_index))  # a pause, not a gap
        assert first.stats["lost_samples"] == 0 and first.stats["restarts"] == 2
        assert_exact([blk for blk in all_a if blk.first_index < offset], 1, BIPOLAR_10V)
        after_a = [blk for blk in all_a if blk.first_index >= offset]
        assert_exact(after_a, 1, BIPOLAR_10V, device_offset=offset)
        assert_exact(after_b, 5, UNIPOLAR_5V, device_offset=offset)
        common = np.intersect1d(indices(after_a), indices(after_b))
        assert len(common) >= 1_000  # one index per scan: both channels carry the same index sequence
        with pytest.raises(SourceConfigError, match="must agree on its range"):
            second.subscribe(5, {"range": 10.24})
    finally:
        release_source(second)
        release_source(first)


def test_channel_union_respects_the_aggregate_rate(fake: FakeDevice):
    fake.plug()
    source = open_teensy(spec(fake.port, rate=125_000.0))
    try:
        for ch in range(4):
            source.subscribe(ch, {"range": 10.24})
        with pytest.raises(SourceConfigError, match="at most 500000 S/s"):
            source.subscribe(4, {"range": 10.24})
        assert source.stats["channels"] == [0, 1, 2, 3]
    finally:
        release_source(source)


def test_junk_and_a_device_already_streaming(fake: FakeDevice):
    fake.plug("--junk", "3000", "--mid-stream")
    source = open_teensy(spec(fake.port))
    try:
        sub = source.subscribe(2, {"range": 10.24})
        blocks = collect(sub, 2_000)
        assert blocks[0].first_index == 0
        assert_exact(blocks, 2, BIPOLAR_10V)
        stats = source.stats
        assert stats["skipped_bytes"] >= 3000 and stats["resyncs"] >= 1
        assert stats["lost_samples"] == 0
    finally:
        release_source(source)


def test_find_lists_ports_that_answer_hello(fake: FakeDevice, monkeypatch: pytest.MonkeyPatch, tmp_path):
    fake.plug()
    silent = FakeDevice(fake.binary, str(tmp_path / "ttySILENT")).plug("--silent")
    try:
        monkeypatch.setenv("SPECTROBOT_TEENSY_PORTS", f"{fake.port},{silent.port},{tmp_path / 'nothing'}")
        found = TeensySource.find()
    finally:
        silent.unplug()
    assert [f["settings"]["channel"] for f in found] == list(range(8))
    assert {f["settings"]["port"] for f in found} == {fake.port}
    assert all(f["settings"]["type"] == "teensy" for f in found)
    camera = found_camera("teensy", found[3])
    assert camera["source"] == "teensy" and camera["type"] == "spectrobot"
    config = camera_config(camera["config"])  # what find prints is a camera config as it stands
    assert config.source == TeensySourceConfig(port=fake.port, channel=3)


@pytest.mark.parametrize(("settings", "problem"), [
    ({"port": ""}, "port='' is invalid"),
    ({"range": 7.0}, "range=7.0 .* allows \\+-10.24, \\+-5.12, \\+-2.56 V bipolar or 0-10.24, 0-5.12 V"),
    ({"range": 2.56, "unipolar": True}, "range=2.56 \\(unipolar=True\\)"),
    ({"sample_rate": 600_000.0}, "sample_rate=600000.0 is invalid: .*<= 500000 S/s"),
    ({"channel": 8}, "channel=8 is invalid .* channels 0..7"),
    ({"channel": "AIN9"}, "channel='AIN9' is invalid"),
])
def test_config_problems(settings, problem):
    base = {"port": "/dev/ttyACM2", "channel": 1, "sample_rate": RATE, "range": 10.24, "unipolar": False}
    with pytest.raises(ValueError, match="Invalid spectrobot camera config") as err:
        TeensySourceConfig(**{**base, **settings})
    assert str(err.value).count(" is invalid") == 1, err.value
    assert re.search(problem, str(err.value)), err.value


def test_config_spec_and_channel_options():
    config = TeensySourceConfig(port=" /dev/ttyACM2 ", channel="AIN1", sample_rate=RATE, range=5.12, unipolar=True)
    assert config.problems() == [] and config.type == "teensy"
    assert config.spec() == SourceSpec("teensy", "/dev/ttyACM2", {"sample_rate": RATE})
    assert config.channel_options() == {"range": 5.12, "unipolar": True}
    assert config.source_class() is TeensySource


def test_an_open_port_is_not_probed_from_outside(fake: FakeDevice):
    fake.plug()
    source = open_teensy(spec(fake.port))
    try:
        sub = source.subscribe(0, {"range": 10.24})
        assert TeensySource.probe(fake.port) is None  # exclusive: a probe cannot steal stream bytes
        assert_exact(collect(sub, 2_000), 0, BIPOLAR_10V)
        assert source.stats["crc_errors"] == 0
    finally:
        release_source(source)


def test_a_port_locked_for_a_moment_is_not_called_busy(fake: FakeDevice):
    """A process forked while we had the port (a subprocess starting) holds its lock until it execs: briefly.
    Here another process holds the lock until connect has been trying for 0.1 s; connect waits it out (a port
    held for good: the fault matrix)."""
    fake.plug()
    code = ("import serial, sys; s = serial.Serial(sys.argv[1], exclusive=True); print('held', flush=True); "
            "sys.stdin.readline()")
    holder = subprocess.Popen([sys.executable, "-c", code, fake.port], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline() == "held\n"
        with concurrent.futures.ThreadPoolExecutor(1) as pool:
            connecting = pool.submit(open_teensy, spec(fake.port))
            time.sleep(0.1)
            assert not connecting.done()  # still waiting for the lock
            holder.stdin.write("go\n")
            holder.stdin.flush()
            source = connecting.result(timeout=10)
        try:
            assert_exact(collect(source.subscribe(0, {"range": 10.24}), 2_000), 0, BIPOLAR_10V)
        finally:
            release_source(source)
    finally:
        holder.kill()
        holder.wait()


def test_replies_that_answer_no_pending_command_are_ignored():
    """Protocol section 2: a late reply, or one to another session's command, never answers ours."""
    source = TeensySource(spec("/dev/null"))
    source._expected = {41: tp.STOP}  # our STOP, token 41, is waiting
    stop_body = bytes([tp.OK]) + tp.STOP_BODY.pack(0, 0, 0, 0)
    frames = tp.FrameDecoder().feed(
        tp.encode_frame(tp.REPLY | tp.STOP, stop_body, counter=40)  # a token we gave up on
        + tp.encode_frame(tp.REPLY | tp.HELLO, bytes([tp.OK]), counter=41)  # our token, another command
        + tp.encode_frame(tp.REPLY | tp.STOP, stop_body, counter=41))  # the answer
    source._handle(frames[:2])
    assert source._replies == {}
    source._handle(frames[2:])
    assert list(source._replies) == [41] and source._replies[41].command == tp.STOP


def test_without_pyserial_find_and_connect_say_how_to_install():
    # one error for a missing SDK on every backend: discovery does not report "nothing found" instead
    code = (
        "import sys; sys.modules['serial'] = None\n"  # as if pyserial were not installed
        "from spectrobot_lerobot.sources.teensy import TeensySource, TeensySourceConfig\n"
        "from spectrobot_lerobot import SpectrobotCamera, SpectrobotCameraConfig\n"
        "for call in (TeensySource.find,\n"
        "             SpectrobotCamera(SpectrobotCameraConfig(source=TeensySourceConfig(port='/dev/null'))).connect):\n"
        "    try:\n        call()\n    except Exception as exc:\n        print(type(exc).__name__, exc)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True).stdout
    lines = out.splitlines()
    assert len(lines) == 2 and all(line.startswith("SourceSdkMissingError") for line in lines), out
    assert all("lerobot_camera_spectrobot[teensy]" in line for line in lines), out
