"""TeensySource against the fake device (the firmware's portable C) on a real pty, read through pyserial."""

from __future__ import annotations

import re
import time

import numpy as np
import pytest
from teensy_fakes import FakeDevice, expected_codes

from spectrobot_lerobot.errors import SourceConfigError, SourceConnectionError, SourceLostError
from spectrobot_lerobot.sources import SampleBlock, SourceSpec, Subscription, acquire_source, release_source
from spectrobot_lerobot.sources import teensy_protocol as tp
from spectrobot_lerobot.sources.teensy import TeensySource

pytestmark = pytest.mark.timeout(30)

RATE = 20_000.0
SCANS_PER_FRAME = 40  # the device's choice at 20 kS/s: 2 ms of scans
BIPOLAR_10V, UNIPOLAR_5V = 0x00, 0x06


def spec(port: str, rate: float = RATE) -> SourceSpec:
    return SourceSpec("teensy", port, {"sample_rate": rate})


def collect(sub: Subscription, until_index: int, timeout: float = 10.0) -> list[SampleBlock]:
    """Blocks until one ends at or past `until_index`."""
    blocks: list[SampleBlock] = []
    deadline = time.monotonic() + timeout
    while not blocks or blocks[-1].end_index < until_index:
        assert time.monotonic() < deadline, f"no sample {until_index} within {timeout} s"
        blocks += sub.read(timeout=0.1)
    return blocks


def indices(blocks: list[SampleBlock]) -> np.ndarray:
    return np.concatenate([np.arange(b.first_index, b.end_index) for b in blocks])


def values(blocks: list[SampleBlock]) -> np.ndarray:
    return np.concatenate([b.data for b in blocks])


def assert_exact(blocks: list[SampleBlock], channel: int, code: int, device_offset: int = 0) -> None:
    """Every sample is the volts of the code the device sent at that scan."""
    idx = indices(blocks)
    np.testing.assert_array_equal(values(blocks), tp.codes_to_volts(expected_codes(channel, idx - device_offset), code))


def test_handshake_exact_volts_and_rate(fake: FakeDevice):
    fake.plug()
    source = acquire_source(spec(fake.port))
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
    first = acquire_source(spec(fake.port))
    second = acquire_source(spec(fake.port))
    try:
        assert first is second
        a = first.subscribe("ch1", {"range": 10.24})
        before = collect(a, 2_000)
        b = second.subscribe("AIN5", {"range": 5.12, "unipolar": True})  # STOP, CONFIG 1+5, START
        offset = first.stats["stream_start_index"]
        assert offset >= before[-1].end_index
        after_b = collect(b, offset + 2_000)
        after_a = [blk for blk in collect(a, offset + 2_000) if blk.first_index >= offset]
        assert indices(before)[-1] + 1 == offset or indices(after_a)[0] == offset  # a pause, not a gap
        assert first.stats["lost_samples"] == 0
        assert_exact(before, 1, BIPOLAR_10V)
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
    source = acquire_source(spec(fake.port, rate=125_000.0))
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
    source = acquire_source(spec(fake.port))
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


def test_corrupt_frames_are_skipped_and_counted_exactly(fake: FakeDevice):
    fake.plug("--corrupt", "5", "--corrupt-header", "9")
    source = acquire_source(spec(fake.port))
    try:
        sub = source.subscribe(0, {"range": 10.24})
        blocks = collect(sub, 20 * SCANS_PER_FRAME)
        idx = indices(blocks)
        missing = np.setdiff1d(np.arange(idx[-1]), idx)
        lost = np.r_[5 * SCANS_PER_FRAME:6 * SCANS_PER_FRAME, 9 * SCANS_PER_FRAME:10 * SCANS_PER_FRAME]
        np.testing.assert_array_equal(missing, lost)
        assert_exact(blocks, 0, BIPOLAR_10V)
        stats = source.stats
        assert stats["lost_samples"] == 2 * SCANS_PER_FRAME
        assert stats["crc_errors"] == 2 and stats["resyncs"] >= 2 and stats["dropped_frames"] == 2
    finally:
        release_source(source)


def test_dropped_frames_give_the_exact_lost_count(fake: FakeDevice):
    fake.plug("--drop", "3", "--drop", "4", "--drop", "11")
    source = acquire_source(spec(fake.port))
    try:
        sub = source.subscribe(3, {"range": 10.24})
        blocks = collect(sub, 20 * SCANS_PER_FRAME)
        gaps = [(a.end_index, b.first_index) for a, b in zip(blocks, blocks[1:], strict=False)
                if b.first_index != a.end_index]
        assert gaps == [(3 * SCANS_PER_FRAME, 5 * SCANS_PER_FRAME), (11 * SCANS_PER_FRAME, 12 * SCANS_PER_FRAME)]
        assert source.stats["lost_samples"] == 3 * SCANS_PER_FRAME and source.stats["crc_errors"] == 0
        assert_exact(blocks, 3, BIPOLAR_10V)
    finally:
        release_source(source)


def test_device_overflow_is_flagged_and_counted_exactly(fake: FakeDevice):
    fake.plug("--stall-at", "3", "--stall-ms", "300")  # 150 frames due, 16 slots: the ring overflows
    source = acquire_source(spec(fake.port))
    try:
        sub = source.subscribe(0, {"range": 10.24})
        blocks = collect(sub, 12_000)
        assert_exact(blocks, 0, BIPOLAR_10V)
    finally:
        release_source(source)
    device = fake.unplug()
    stats = source.stats
    assert device["overflow_events"] == 1 and stats["device_overflows"] == 1
    assert device["dropped_scans"] > 0 and stats["lost_samples"] == device["dropped_scans"]
    assert stats["dropped_frames"] == 0  # discarded on the device, never sent: no counter gap


def test_a_device_that_never_answers(fake: FakeDevice):
    fake.plug("--silent")
    started = time.monotonic()
    with pytest.raises(SourceConnectionError, match="no answer to HELLO within 2 s") as err:
        acquire_source(spec(fake.port))
    assert fake.port in str(err.value)
    assert time.monotonic() - started < 3.0


def test_another_protocol_version_is_named(fake: FakeDevice):
    fake.plug("--version", "2")
    with pytest.raises(SourceConnectionError, match="speaks protocol version 2, this host speaks version 1"):
        acquire_source(spec(fake.port))


def test_a_rejected_config_names_the_device_reason(fake: FakeDevice):
    fake.plug("--reject-config", "ADC does not respond on SPI")
    source = acquire_source(spec(fake.port))
    try:
        with pytest.raises(SourceConfigError, match="rejected CONFIG .*: ADC does not respond on SPI"):
            source.subscribe(0, {"range": 10.24})
        assert source.stats["channels"] == []
    finally:
        release_source(source)


def test_the_device_aggregate_limit_is_checked_before_asking(fake: FakeDevice):
    fake.plug("--max-rate", "10000")
    source = acquire_source(spec(fake.port))
    try:
        with pytest.raises(SourceConfigError, match="converts at most 10000 S/s"):
            source.subscribe(0, {"range": 10.24})
    finally:
        release_source(source)


def test_a_rate_the_device_cannot_make_is_rejected_at_connect(fake: FakeDevice):
    fake.plug("--clock", "1000")
    with pytest.raises(SourceConfigError, match="rejected CONFIG.*sample rate outside"):
        acquire_source(spec(fake.port))


def test_port_closed_mid_stream_then_replug(fake: FakeDevice):
    fake.plug("--exit-after", "100")
    source = acquire_source(spec(fake.port))
    try:
        sub = source.subscribe(1, {"range": 10.24})
        collect(sub, 1_000)
        fake.wait_exit()
        gone = time.monotonic()
        with pytest.raises(SourceLostError, match="stopped answering") as err:
            while time.monotonic() - gone < 1.0:
                sub.read(timeout=0.05)
        assert fake.port in str(err.value)
        assert time.monotonic() - gone < 1.0
    finally:
        release_source(source)
    fake.unplug()
    fake.plug()
    source = acquire_source(spec(fake.port))
    try:
        blocks = collect(source.subscribe(1, {"range": 10.24}), 1_000)
        assert_exact(blocks, 1, BIPOLAR_10V)
    finally:
        release_source(source)


def test_a_missing_port_is_a_connection_error(tmp_path):
    with pytest.raises(SourceConnectionError, match="cannot open the serial port"):
        acquire_source(spec(str(tmp_path / "ttyACM9")))


def test_find_lists_ports_that_answer_hello(fake: FakeDevice, monkeypatch: pytest.MonkeyPatch, tmp_path):
    fake.plug()
    silent = FakeDevice(fake.binary, str(tmp_path / "ttySILENT")).plug("--silent")
    try:
        monkeypatch.setenv("SPECTROBOT_TEENSY_PORTS", f"{fake.port},{silent.port},{tmp_path / 'nothing'}")
        found = TeensySource.find()
    finally:
        silent.unplug()
    assert [f["config"]["channel"] for f in found] == list(range(8))
    assert {f["config"]["port"] for f in found} == {fake.port}
    assert all(f["source"] == "teensy" and f["type"] == "spectrobot" for f in found)


@pytest.mark.parametrize(("settings", "problem"), [
    ({"port": ""}, "port='' is invalid"),
    ({"range": 7.0}, "range=7.0 .* allows \\+-10.24, \\+-5.12, \\+-2.56 V bipolar or 0-10.24, 0-5.12 V"),
    ({"range": 2.56, "unipolar": True}, "range=2.56 \\(unipolar=True\\)"),
    ({"sample_rate": 600_000.0}, "sample_rate=600000.0 is invalid .* 500000"),
    ({"channel": 8}, "channel=8 is invalid .* channels 0..7"),
    ({"channel": "AIN9"}, "channel='AIN9' is invalid"),
])
def test_settings_problems(settings, problem):
    base = {"port": "/dev/ttyACM2", "channel": 1, "sample_rate": RATE, "range": 10.24, "unipolar": False}
    problems = TeensySource.settings_problems({**base, **settings})
    assert len(problems) == 1
    assert re.search(problem, problems[0]), problems


def test_spec_for_and_valid_settings():
    settings = {"port": "/dev/ttyACM2", "channel": "AIN1", "sample_rate": RATE, "range": 5.12, "unipolar": True}
    assert TeensySource.settings_problems(settings) == []
    source_spec, channel, options = TeensySource.spec_for(settings)
    assert source_spec == SourceSpec("teensy", "/dev/ttyACM2", {"sample_rate": RATE})
    assert channel == "AIN1" and options == {"range": 5.12, "unipolar": True}


def test_an_open_port_is_not_probed_from_outside(fake: FakeDevice):
    fake.plug()
    source = acquire_source(spec(fake.port))
    try:
        sub = source.subscribe(0, {"range": 10.24})
        assert TeensySource.probe(fake.port) is None  # exclusive: a probe cannot steal stream bytes
        assert_exact(collect(sub, 2_000), 0, BIPOLAR_10V)
        assert source.stats["crc_errors"] == 0
    finally:
        release_source(source)
