"""The fault matrix, Teensy rows: what the Teensy 4.1 + ADS8688 backend does when the device, the link or
the settings go wrong. Every row states the fault and its exact outcome: the error type and message, the
time to notice, the lost count, and that nothing is left running (spectrobot threads, this process's fds,
the source registry).

The device is the fake Teensy (firmware/teensy41_ads8688/host/fake_device.c: the firmware's own portable C,
built here with the host compiler) on a real pseudo-terminal, read through pyserial. Faults are injected
with its options (corrupt, forged, truncated, dropped or muted frames, a silent or babbling device,
another protocol version) or with signals to its process (killed, frozen, unplugged and replugged).
Timings are measured from the fault to the first error a control loop sees (`read_latest`).
"""

from __future__ import annotations

import contextlib
import re
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import serial

from spectrobot_lerobot import SpectrobotCamera, SpectrobotCameraConfig
from spectrobot_lerobot.errors import CameraConfigError, SourceConfigError, SourceConnectionError, SourceLostError
from spectrobot_lerobot.sources import (
    SimulatedSourceConfig,
    Subscription,
    TeensySourceConfig,
    acquire_source,
    open_sources,
    release_source,
)
from spectrobot_lerobot.sources.teensy import TeensySource

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "teensy"))  # the fake device's helpers
from leftovers import open_fds, own_threads  # noqa: E402
from system_parts import CC, missing  # noqa: E402
from teensy_fakes import FakeDevice, assert_exact, build, compiler, indices  # noqa: E402

pytestmark = pytest.mark.timeout(120)

RATE = 20_000.0
SPF = 40  # scans per frame at 20 kS/s: 2 ms
BIPOLAR_10V = 0x00


# ---- what "nothing left running" means ---------------------------------------------------------------
@pytest.fixture(scope="module")
def fake_binary(tmp_path_factory: pytest.TempPathFactory) -> Path:
    cc = compiler()
    if cc is None:
        missing("a host C compiler (cc) to build the fake device", CC[1])
    return build(tmp_path_factory.mktemp("teensy-faults"), cc)["fake_device"]


@pytest.fixture
def plug(fake_binary: Path, tmp_path: Path) -> Iterator[Callable[..., FakeDevice]]:
    """plug(*options, name=...) -> a fake Teensy on its own pty; every one is unplugged at the end."""
    devices: list[FakeDevice] = []

    def make(*options: str, name: str = "ttyFAKE0") -> FakeDevice:
        devices.append(FakeDevice(fake_binary, str(tmp_path / name)).plug(*options))
        return devices[-1]

    yield make
    for device in devices:
        device.unplug()


def camera(port: str, **source: Any) -> SpectrobotCamera:
    settings = {"port": port, "channel": 0, "sample_rate": RATE} | source
    return SpectrobotCamera(SpectrobotCameraConfig(source=TeensySourceConfig(**settings), n_fft=64, width=32,
                                                   height=32))


def first_error(read: Callable[[], Any], kind: type[BaseException], since: float, limit: float = 5.0) -> tuple[
        BaseException, float]:
    """Calls `read` like a control loop until it raises `kind`: (the error, seconds since `since`)."""
    while True:
        try:
            read()
        except kind as exc:
            return exc, time.monotonic() - since
        assert time.monotonic() - since < limit, f"no {kind.__name__} within {limit} s"
        time.sleep(0.005)


def assert_bounded(read: Callable[[], Any], kind: type[BaseException], polls: int = 60) -> None:
    """A dead device polled again and again: a new error object each time, with a traceback (and chain)
    of constant size, not one growing by a frame per raise."""
    errors = []
    for _ in range(polls):
        try:
            read()
        except kind as exc:
            errors.append(exc)
        time.sleep(0.005)
    assert len(errors) == polls
    assert len({id(e) for e in errors}) == polls  # fresh each time (the list keeps them alive)
    sizes = {len(traceback.format_exception(e)) for e in errors}
    assert len(sizes) == 1 and max(sizes) < 100, sizes
    chain, depth = errors[-1], 0
    while chain is not None:
        chain, depth = chain.__cause__ or chain.__context__, depth + 1
    assert depth <= 6


# ---- connect-time rows ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class ConnectRow:
    name: str
    device: tuple[str, ...] | None  # the fake device's options; None: nothing on the port
    error: type[BaseException]  # exactly this type
    message: str  # a regex the message matches
    notice: tuple[float, float]  # seconds from building the camera to the error
    source: dict[str, Any] = field(default_factory=dict)  # TeensySourceConfig settings
    hold_port: bool = False  # another program holds the port open


PORT = r"teensy '[^']*ttyFAKE0'"
CONNECT_ROWS = [
    ConnectRow("port absent", None, SourceConnectionError,
               PORT + r": cannot open the serial port \(.*No such file or directory.*\); is the Teensy plugged in\?",
               (0.0, 0.3)),
    ConnectRow("port held by another program", (), SourceConnectionError,
               PORT + r": cannot open the serial port \(.*Could not exclusively lock port .*\); another program holds "
               r"the port \(a serial monitor, spectrobot-view, another recording\); close it first", (0.5, 1.0),
               hold_port=True),  # teensy.BUSY_GRACE_S: a lock held only while a process starts is waited out
    ConnectRow("port silent", ("--silent",), SourceConnectionError,
               PORT + r": no answer to HELLO within 2 s: the port is open but the device sends nothing; is it a "
               r"Teensy running firmware/teensy41_ads8688", (2.0, 2.7)),
    ConnectRow("another device on the port", ("--babble",), SourceConnectionError,
               PORT + r": no answer to HELLO within 2 s: \d+ bytes arrived, none of them a protocol frame: another "
               r"device is on this port", (2.0, 2.7)),
    ConnectRow("another protocol version", ("--version", "2"), SourceConnectionError,
               PORT + r" speaks protocol version 2, this host speaks version 1: flash firmware/teensy41_ads8688",
               (0.0, 0.5)),
    ConnectRow("pty closed during the handshake", ("--exit-on-command", "1"), SourceConnectionError,
               PORT + r": the port closed during the handshake \(.*\); is the Teensy resetting or being flashed\?",
               (0.0, 0.5)),
    ConnectRow("CONFIG refused by the device", ("--reject-config", "ADC does not respond on SPI"), SourceConfigError,
               PORT + r" rejected CONFIG \(channels \[0\], sample_rate=20000\): ADC does not respond on SPI",
               (0.0, 0.5)),
    ConnectRow("channels x rate above the device's aggregate limit", ("--max-rate", "10000"), SourceConfigError,
               PORT + r": channels \[0\] at 20000 S/s need 20000 S/s; the ADS8688 converts at most 10000 S/s over all "
               r"channels: use a lower sample_rate", (0.0, 0.5)),
    ConnectRow("a rate the sampling timer cannot make", ("--clock", "1000"), SourceConfigError,
               PORT + r" rejected CONFIG \(channels \[\], sample_rate=20000\): sample rate outside what the sampling "
               r"timer can make", (0.0, 0.5)),
    ConnectRow("a rate the timer makes only approximately", ("--clock", "1000"), SourceConfigError,
               r"SpectrobotCamera\(teensy .*ttyFAKE0, channel 0\): the device delivers 333.333 S/s on 'AIN0' but "
               r"sample_rate=300 was configured \(tolerance 0.1%\); set source.sample_rate: 333.333", (0.0, 0.5),
               source={"sample_rate": 300.0}),
    ConnectRow("config invalid: range", None, CameraConfigError,
               r"Invalid spectrobot camera config: source.range=3.0 \(unipolar=False\) is invalid for source type "
               r"'teensy': the ADS8688 allows \+-10.24, \+-5.12, \+-2.56 V bipolar", (0.0, 0.1), source={"range": 3.0}),
    ConnectRow("config invalid: channel", None, CameraConfigError,
               r"source.channel=8 is invalid for source type 'teensy': the ADS8688 has channels 0..7", (0.0, 0.1),
               source={"channel": 8}),
    ConnectRow("config invalid: port", None, CameraConfigError, r"source.port='' is invalid for source type 'teensy'",
               (0.0, 0.1), source={"port": ""}),
]


@pytest.mark.parametrize("row", CONNECT_ROWS, ids=[r.name for r in CONNECT_ROWS])
def test_connect_fault(clean, row: ConnectRow, plug, tmp_path: Path):
    port = str(tmp_path / "ttyFAKE0")
    fake = plug(*row.device) if row.device is not None else None
    holder = serial.Serial(port, exclusive=True) if row.hold_port else None
    try:
        started = time.monotonic()
        with pytest.raises(row.error) as err:
            camera(**{"port": port, **row.source}).connect()
        took = time.monotonic() - started
    finally:
        if holder is not None:
            holder.close()
    print(f"{row.name}: {type(err.value).__name__} after {took:.3f} s")  # shown with pytest -s
    assert type(err.value) is row.error  # a connect failure is not reported as a lost device (and so on)
    assert not isinstance(err.value, SourceLostError)
    assert row.notice[0] <= took < row.notice[1], took
    assert re.search(row.message, str(err.value)), str(err.value)
    if fake is not None:
        fake.unplug()


# ---- rows while streaming -------------------------------------------------------------------------------
@dataclass
class Streaming:
    """A camera on channel 0 of a fake Teensy plus a tap: a raw subscription on the same channel (the
    same shared connection) that keeps every block, so the test sees each sample's index and value."""

    fake: FakeDevice
    cam: SpectrobotCamera
    source: TeensySource
    tap: Subscription | None
    blocks: list = field(default_factory=list)

    def take(self, until_index: int, timeout: float = 10.0) -> None:
        deadline = time.monotonic() + timeout
        while not self.blocks or self.blocks[-1].end_index < until_index:
            assert time.monotonic() < deadline, f"no sample {until_index} within {timeout} s"
            assert self.tap is not None
            self.blocks += self.tap.read(timeout=0.1)

    def missing(self) -> list[tuple[int, int]]:
        """The index ranges the tap never received, from 0 to its newest sample."""
        got = np.zeros(self.blocks[-1].end_index, dtype=bool)
        got[indices(self.blocks)] = True
        edges = np.flatnonzero(np.diff(np.r_[1, got.astype(np.int8), 1]))
        return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]

    def release_tap(self) -> None:
        if self.tap is not None:
            self.source.unsubscribe(self.tap)
            release_source(self.source)
            self.tap = None


def unplug(s: Streaming) -> float:
    s.fake.wait_exit()  # --exit-after: the device closed its end, as a pulled cable does
    return time.monotonic()


def kill(s: Streaming) -> float:
    assert s.fake.proc is not None
    s.fake.proc.send_signal(signal.SIGKILL)
    s.fake.wait_exit()
    return time.monotonic()


def freeze(s: Streaming) -> float:
    assert s.fake.proc is not None
    s.fake.proc.send_signal(signal.SIGSTOP)  # the process hangs; its end of the pty stays open
    return time.monotonic()


def thaw(s: Streaming) -> None:
    assert s.fake.proc is not None
    s.fake.proc.send_signal(signal.SIGCONT)
    resumed = time.monotonic()
    while True:  # frames again, by themselves, within a second
        try:
            s.cam.read_latest(max_age_ms=10_000)
            break
        except SourceLostError:
            assert time.monotonic() - resumed < 1.0
            time.sleep(0.005)


def replug(s: Streaming) -> float:
    s.fake.unplug()  # the device restarts: gone, then back on the same port name
    s.fake.plug()
    return time.monotonic()


def reconnect(s: Streaming) -> None:
    s.release_tap()
    s.cam.disconnect()
    s.cam.connect()  # the documented way back: disconnect, connect
    time.sleep(0.2)
    assert s.cam.read_latest().shape == (32, 32, 3)
    assert s.cam.frame_info.lost_samples == 0


def restart_after_mute(s: Streaming) -> float:
    s.take(100 * SPF)  # --mute-after 100: the device puts nothing more on the wire...
    time.sleep(0.06)  # ...for about 30 frames, which it counts as sent
    s.source.subscribe(1, {"range": 10.24})  # a second camera: STOP (its end index), CONFIG, START
    return time.monotonic()


@dataclass(frozen=True)
class StreamRow:
    name: str
    device: tuple[str, ...] = ()  # the fake device's options
    inject: Callable[[Streaming], float] | None = None  # the test's part of the fault; returns when it struck
    error: type[BaseException] | None = None  # what read_latest raises, exactly this type
    message: str = ""
    notice: tuple[float, float] = (0.0, 1.0)  # seconds from the fault to the error
    recover: Callable[[Streaming], None] | None = None
    lost: int | Callable[[dict[str, Any]], int] = 0  # exact lost scans (from the device's summary)
    missing: Callable[[dict[str, Any]], list[tuple[int, int]]] | None = None  # the index ranges lost
    counters: dict[str, int] = field(default_factory=dict)  # exact values in source.stats
    until: int = 80 * SPF  # stream at least this far before checking
    accounted: bool = True  # the stream ended with STOP: every scan the device sent is on the host's line


def frames(*numbers: int) -> Callable[[dict[str, Any]], list[tuple[int, int]]]:
    """The index ranges of these data frames (counters), adjacent ones joined."""
    ranges: list[tuple[int, int]] = []
    for k in sorted(numbers):
        if ranges and ranges[-1][1] == k * SPF:
            ranges[-1] = (ranges[-1][0], (k + 1) * SPF)
        else:
            ranges.append((k * SPF, (k + 1) * SPF))
    return lambda summary: ranges


STREAM_ROWS = [
    StreamRow("pty closed (unplugged)", ("--exit-after", "150"), unplug, SourceLostError,
              PORT + r": the device stopped answering \(.*\); unplugged\? Reconnect the camera after plugging it back "
              r"in", (0.0, 1.0), until=100 * SPF, accounted=False),
    StreamRow("device process killed", (), kill, SourceLostError,
              PORT + r": the device stopped answering \(.*\); unplugged\?", (0.0, 1.0), accounted=False),
    StreamRow("device frozen, then recovers", (), freeze, SourceLostError,
              PORT + r": streaming, but no data for 1.\d s \(a frame is due every 2 ms\): the device froze or its USB "
              r"link stalled; the port is still open", (1.0, 1.5), thaw, lost=lambda d: d["dropped_scans"],
              counters={"crc_errors": 0, "rejected_frames": 0}),
    StreamRow("device restarted (replugged)", (), replug, SourceLostError,
              PORT + r": the device stopped answering \(.*\); unplugged\?", (0.0, 1.0), reconnect, accounted=False),
    StreamRow("payload bit flipped", ("--corrupt", "30"), missing=frames(30), lost=SPF,
              counters={"crc_errors": 1, "dropped_frames": 1, "rejected_frames": 0}),
    StreamRow("header bit flipped", ("--corrupt-header", "31"), missing=frames(31), lost=SPF,
              counters={"crc_errors": 1, "dropped_frames": 1, "rejected_frames": 0}),
    StreamRow("frame truncated", ("--truncate", "32"), missing=frames(32), lost=SPF,
              counters={"crc_errors": 1, "dropped_frames": 1, "rejected_frames": 0}),
    StreamRow("false sync word", ("--false-sync", "33"), missing=frames(), lost=0,
              counters={"crc_errors": 1, "dropped_frames": 0, "rejected_frames": 0}),
    StreamRow("frames lost on the link", ("--drop", "34", "--drop", "35", "--drop", "50"), missing=frames(34, 35, 50),
              lost=3 * SPF, counters={"crc_errors": 0, "dropped_frames": 3, "rejected_frames": 0}),
    StreamRow("forged header: first_index +1,000,000", ("--forge-index", "36"), missing=frames(36), lost=SPF,
              counters={"crc_errors": 0, "dropped_frames": 1, "rejected_frames": 1, "stale_frames": 0}),
    StreamRow("forged header: counter +1000", ("--forge-counter", "37"), missing=frames(37), lost=SPF,
              counters={"crc_errors": 0, "dropped_frames": 1, "rejected_frames": 1}),
    StreamRow("host stalled: the device's ring overflows", ("--stall-at", "38", "--stall-ms", "800"),
              lost=lambda d: d["dropped_scans"], until=12_000,
              counters={"device_overflows": 1, "crc_errors": 0, "dropped_frames": 0, "rejected_frames": 0}),
    StreamRow("frames lost just before a STOP", ("--mute-after", "100"), restart_after_mute,
              missing=lambda d: [(100 * SPF, d["stream_ends"][0])], lost=lambda d: d["stream_ends"][0] - 100 * SPF,
              counters={"crc_errors": 0, "rejected_frames": 0, "restarts": 2}, until=0),
]


@pytest.mark.parametrize("row", STREAM_ROWS, ids=[r.name for r in STREAM_ROWS])
def test_stream_fault(clean, row: StreamRow, plug):
    fake = plug(*row.device)
    config = TeensySourceConfig(port=fake.port, channel=0, sample_rate=RATE)
    source = acquire_source(config.spec(), TeensySource)
    assert isinstance(source, TeensySource)
    s = Streaming(fake, camera(fake.port), source, source.subscribe(0, config.channel_options(), max_seconds=60))
    try:
        s.cam.connect()
        s.take(10 * SPF)
        struck = row.inject(s) if row.inject else time.monotonic()
        if row.error is not None:
            error, took = first_error(lambda: s.cam.read_latest(max_age_ms=10_000), row.error, struck)
            print(f"{row.name}: {type(error).__name__} {took:.3f} s after the fault")  # shown with pytest -s
            assert type(error) is row.error
            assert re.search(row.message, str(error)), str(error)
            assert row.notice[0] <= took < row.notice[1], took
            assert_bounded(lambda: s.cam.read_latest(max_age_ms=10_000), row.error)
            if s.tap is not None:
                with contextlib.suppress(row.error):  # what arrived before the fault, then the error
                    s.blocks += s.tap.read()
                assert_bounded(s.tap.read, row.error)
        if row.recover is not None:
            row.recover(s)
        if row.error is None or row.recover is thaw:  # the stream goes on: check every sample and count
            s.take(row.until)
            s.blocks += s.tap.read(timeout=0.05)  # past any burst of losses, then 20 clean frames more
            s.take(s.blocks[-1].end_index + 20 * SPF)
            time.sleep(0.1)  # the camera's frame clock catches up
            info, stats = s.cam.frame_info, settled_stats(source)
            assert info is not None
            # each count against what the tap misses up to that count's own newest sample: the stream goes
            # on meanwhile, and a loaded host can lose more after the tap's last read (a device overflow)
            s.take(max(stats["index_end"], info.newest_index + 1))
            assert info.lost_samples == missing_before(s, info.newest_index + 1)
            assert stats["lost_samples"] == missing_before(s, stats["index_end"])
            offset = stats["stream_start_index"]  # the device restarts its count with each stream
            for part, device_offset in (([b for b in s.blocks if b.first_index < offset], 0),
                                        ([b for b in s.blocks if b.first_index >= offset], offset)):
                if part:
                    assert_exact(part, 0, BIPOLAR_10V, device_offset)  # nothing invented, nothing misplaced
            assert {k: stats[k] for k in row.counters} == row.counters
            assert s.cam.read_latest().shape == (32, 32, 3)  # streaming: a fresh frame, no error
    finally:
        s.release_tap()
        if s.cam.is_connected:
            s.cam.disconnect()
    summary = fake.unplug()
    stats = source.stats
    if row.accounted:
        lost = row.lost(summary) if callable(row.lost) else row.lost
        assert stats["lost_samples"] == lost
        assert stats["index_end"] == summary["scans_sent"]  # every scan sent: received or counted lost
        if row.missing is not None:
            assert s.missing() == row.missing(summary)
        assert stats["device_overflows"] == summary["overflow_events"]


def missing_before(s: Streaming, end: int) -> int:
    """How many of the indices 0 .. end - 1 the tap never received."""
    return int(np.setdiff1d(np.arange(end), indices(s.blocks)).size)


def settled_stats(source: TeensySource) -> dict:
    """The source's counters, read until two reads agree: `stats` takes no lock (a frame-rate caller must
    not wait on the reader), so one read can pair a frame's lost scans with the index before it."""
    keys = ("lost_samples", "index_end")
    before = source.stats
    while True:
        now = source.stats
        if all(now[k] == before[k] for k in keys):
            return now
        before = now


# ---- lifecycle ----------------------------------------------------------------------------------------
def test_a_teensy_in_its_handshake_blocks_no_other_camera(clean, plug):
    """Item 8: a 2 s handshake (a silent Teensy) delays only the cameras of that port."""
    silent, healthy = plug("--silent", name="ttySILENT"), plug(name="ttyOK")
    errors: list[BaseException] = []

    def connect(cam: SpectrobotCamera) -> None:
        try:
            cam.connect()
        except BaseException as exc:
            errors.append(exc)

    waiting = [threading.Thread(target=connect, args=(camera(silent.port, channel=ch),)) for ch in (0, 1)]
    started = time.monotonic()
    waiting[0].start()
    while ("teensy", silent.port) not in open_sources():
        time.sleep(0.001)
    waiting[1].start()  # a second camera on the same port waits for that handshake
    t0 = time.monotonic()
    other = camera(healthy.port)
    other.connect()
    assert other.read_latest().shape == (32, 32, 3)
    other.disconnect()
    simulated = SpectrobotCamera(SpectrobotCameraConfig(source=SimulatedSourceConfig(), n_fft=64, width=32))
    simulated.connect()
    simulated.disconnect()
    assert time.monotonic() - t0 < 1.0  # not behind the silent port's 2 s
    assert ("teensy", silent.port) in open_sources()  # still in its handshake
    for thread in waiting:
        thread.join(5.0)
    assert time.monotonic() - started >= 2.0
    assert len(errors) == 2 and all(type(e) is SourceConnectionError for e in errors)
    assert all("no answer to HELLO within 2 s: the port is open but the device sends nothing" in str(e)
               for e in errors)
    assert errors[0] is not errors[1]


@pytest.mark.slow
def test_a_thousand_connect_disconnect_cycles_leak_nothing(clean, plug):
    fake = plug()
    cam = SpectrobotCamera(SpectrobotCameraConfig(
        source=TeensySourceConfig(port=fake.port, sample_rate=200_000.0), n_fft=64, width=16, height=16, fps=240))
    cam.connect()  # the first cycle's imports and frame clock
    cam.disconnect()
    threads, fds = own_threads(), open_fds()
    for _ in range(1000):
        cam.connect()
        assert cam.read_latest().shape == (16, 16, 3)
        cam.disconnect()
    assert own_threads() == threads and open_fds() == fds
    assert fake.unplug()["streams"] == 1001  # every cycle really opened the port and streamed
