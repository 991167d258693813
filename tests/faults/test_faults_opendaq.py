"""The fault matrix, openDAQ rows: every fault of an openDAQ device, against real openDAQ server processes.

Each row names the fault, how it is injected, and its exact outcome: the error type and message, the time
to notice, the lost count (checked against the device's own clock), and that nothing is left running
(registry entries, spectrobot threads, openDAQ's native threads, fds, listening sockets).

Run inside the private network namespace: `scripts/test.sh tests/faults/test_faults_opendaq.py`.
"""

from __future__ import annotations

import re
import threading
import time
import traceback
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager
from dataclasses import dataclass, field
from itertools import pairwise
from typing import Any

import pytest
from opendaq_fixtures import (
    WRAPPER,
    Leftovers,
    OpenDAQServer,
    assert_shows_the_sine,
    endpoint,
    in_private_netns,
    listening_sockets,
    native_threads,
    open_fds,
)
from system_parts import OPENDAQ, require_module

from spectrobot_lerobot import SpectrobotCamera, SpectrobotCameraConfig
from spectrobot_lerobot.errors import SourceConfigError, SourceConnectionError, SourceLostError, StreamFormatError
from spectrobot_lerobot.sources import OpenDAQSourceConfig, SampleBlock, acquire_source, release_source
from spectrobot_lerobot.sources.opendaq import OpenDAQSource
from spectrobot_lerobot.sources.opendaq_pool import close_idle_devices, kept_devices

pytestmark = pytest.mark.timeout(120, method="thread")  # a hang inside the SDK holds the GIL

RATE = 20_000.0
PORT = 7432  # the rows' own server
PORT_WARM, PORT_ABSENT, PORT_SILENT, PORT_GARBAGE, PORT_OTHER = 7433, 7434, 7435, 7436, 7437
PREFIXES = ("daq.lt://, daq.nd://, daq.ns://, daq.opcua://, daq.simulator://, daq.ws://, daqref://, "
            "miniaudio://")
SERVER_ARGS = ("--rate", "20000", "--frequency", "2000", "--py-rate", "20000", "--py-frequency", "3000")
PY_SINE_HZ = 3_000.0  # SERVER_ARGS' PySine (amplitude 1.0)
WINDOW = {"n_fft": 512, "db_min": -70, "db_max": 40}
NOT_CONNECTED = ("openDAQ device '{connection}' is not connected (ConfigurationStatus=Reconnecting, "
                 "StreamingStatus_OpenDAQNativeStreaming_1=Reconnecting); openDAQ keeps reconnecting")


def camera(connection: str, channel: str = "PySine", rate: float = RATE, **source: Any) -> SpectrobotCamera:
    return SpectrobotCamera(SpectrobotCameraConfig(
        source=OpenDAQSourceConfig(connection=connection, channel=channel, sample_rate=rate, **source),
        **WINDOW, width=32))  # width 32: a 0.4 s history, so connect() is quick


@pytest.fixture(scope="module", autouse=True)
def warm_sdk() -> None:
    """Refuse to run outside the private netns; then use the SDK once, so that what it opens once per
    process (modules, workers, the fds of a first failed connect) is in every row's 'before'."""
    require_module(*OPENDAQ)  # a skip here, a failure in CI
    if not in_private_netns():
        pytest.fail(f"openDAQ rows create openDAQ Instances: run them in a private network namespace:\n  {WRAPPER}",
                    pytrace=False)
    server = OpenDAQServer(PORT_WARM, *SERVER_ARGS).start()
    try:
        cam = camera(server.connection)
        cam.connect()
        cam.disconnect()
        with endpoint("silent", PORT_SILENT) as silent, pytest.raises(SourceConnectionError):
            camera(silent.connection).connect()
    finally:
        server.stop()
        close_idle_devices()


@pytest.fixture
def server() -> Iterator[OpenDAQServer]:
    srv = OpenDAQServer(PORT, *SERVER_ARGS).start()
    try:
        yield srv
    finally:
        srv.stop()
        close_idle_devices(srv.connection)


@pytest.fixture
def clean(server: OpenDAQServer) -> Iterator[Leftovers]:
    """Nothing a row starts outlives it (checked before its server stops)."""
    before = Leftovers.now()
    yield before
    before.check()


# ---- faults at connect(): the exact error, in time, and nothing left behind ------------------------------
@contextmanager
def served(*args: str) -> Iterator[str]:
    srv = OpenDAQServer(PORT_OTHER, *args).start()
    try:
        yield srv.connection
    finally:
        srv.stop()
        close_idle_devices(srv.connection)


@contextmanager
def fake(kind: str, port: int) -> Iterator[str]:
    with endpoint(kind, port) as e:
        yield e.connection


@contextmanager
def absent() -> Iterator[str]:
    yield f"daq.nd://127.0.0.1:{PORT_ABSENT}"


@dataclass(frozen=True)
class ConnectFault:
    name: str
    target: Callable[[], AbstractContextManager[str]]  # yields the connection string
    source: dict[str, Any]
    error: type[BaseException]
    message: str  # exact, with {connection}
    notice_s: float


def _no_device(connection_var: str = "{connection}") -> str:
    return (f"openDAQ could not open connection='{connection_var}': Failed to create device from connection "
            f"string '{connection_var}' and config. Is the device on and reachable? Prefixes this installation "
            f"understands: {PREFIXES}")


REF_SIGNALS = "0: 'AI0' (channel 'RefCh0'), 1: 'AI1' (channel 'RefCh1')"
CONNECT_FAULTS = [
    ConnectFault("config invalid: not a connection string", absent, {"connection": "192.168.1.20"}, ValueError,
                 "Invalid spectrobot camera config: source.connection='192.168.1.20' is invalid for source type "
                 "'opendaq': give an openDAQ connection string such as 'daq.nd://192.168.1.20', "
                 "'daq.ns://192.168.1.20:7420' or 'daqref://device0'", 0.1),
    ConnectFault("config invalid: unknown prefix", absent, {"connection": "daq.nope://127.0.0.1"},
                 SourceConnectionError, _no_device("daq.nope://127.0.0.1"), 2.0),
    ConnectFault("port absent", absent, {}, SourceConnectionError, _no_device(), 2.0),
    ConnectFault("port silent (accepts, never answers)", lambda: fake("silent", PORT_SILENT), {},
                 SourceConnectionError, _no_device(), 2.0),
    ConnectFault("port speaks another protocol", lambda: fake("garbage", PORT_GARBAGE), {},
                 SourceConnectionError, _no_device(), 2.0),
    ConnectFault("wrong device: no such signal", lambda: served("--py-rate", "0"), {}, SourceConfigError,
                 f"channel='PySine' is not a signal of the openDAQ device at '{{connection}}'; allowed: {REF_SIGNALS}",
                 2.0),
    ConnectFault("wrong device: rate differs", lambda: served(*SERVER_ARGS), {"rate": 25_000.0}, SourceConfigError,
                 "sample_rate=25000 S/s does not match signal 'PySine' of '{connection}', which delivers 20000 S/s "
                 "(from its domain descriptor); set sample_rate to the device's rate or set the device's rate "
                 "property", 2.0),
    ConnectFault("config invalid: selection label", lambda: served(*SERVER_ARGS),
                 {"channel": "AI0", "channel_properties": {"Waveform": "Triangle"}}, SourceConfigError,
                 "channel_properties: 'Triangle' is not a valid value of 'Waveform'; allowed: 0 ('Sine'), "
                 "1 ('Rect'), 2 ('None'), 3 ('Counter'), 4 ('Constant')", 2.0),
    ConnectFault("config invalid: property name", lambda: served(*SERVER_ARGS),
                 {"channel": "AI0", "channel_properties": {"Wavefrom": 0}}, SourceConfigError,
                 "channel_properties: 'Wavefrom' is not a property of channel 'RefCh0'; allowed: ['Waveform', "
                 "'Frequency', 'DC', 'Amplitude', 'NoiseAmplitude', 'UseGlobalSampleRate', 'ClientSideScaling', "
                 "'TestReadOnly', 'CustomRange', 'FixedPacketSize', 'Offset']", 2.0),
    ConnectFault("config invalid: property out of range", lambda: served(*SERVER_ARGS),
                 {"channel": "AI0", "channel_properties": {"Amplitude": 99.0}}, SourceConfigError,
                 "channel_properties: Amplitude=99.0 is out of range; allowed 0 .. 10", 2.0),
    ConnectFault("config invalid: device rate out of range", lambda: served(*SERVER_ARGS),
                 {"channel": "AI0", "device_properties": {"GlobalSampleRate": 5e6}}, SourceConfigError,
                 "device_properties: GlobalSampleRate=5000000.0 is out of range; allowed 1 .. 1e+06", 2.0),
]


def _camera_for(row: ConnectFault, connection: str) -> SpectrobotCamera:
    source = {"connection": connection, **row.source}
    return camera(source.pop("connection"), source.pop("channel", "PySine"), source.pop("rate", RATE), **source)


@pytest.mark.parametrize("row", CONNECT_FAULTS, ids=[r.name for r in CONNECT_FAULTS])
def test_connect_fault(row: ConnectFault) -> None:
    with row.target() as connection:
        before = Leftovers.now()
        expected = row.message.format(connection=row.source.get("connection", connection))
        start = time.monotonic()
        with pytest.raises(row.error) as caught:
            _camera_for(row, connection).connect()
        took = time.monotonic() - start
        assert str(caught.value) == expected
        assert took < row.notice_s, f"noticed after {took:.2f} s"
        before.check()


# ---- faults while streaming: noticed in time, resumed, the loss counted on the device clock -------------
@dataclass(frozen=True)
class StreamFault:
    name: str
    inject: Callable[[OpenDAQServer], None]
    recover: Callable[[OpenDAQServer], None]
    error: type[BaseException] | None  # None: no error, only a counted loss
    message: str  # exact (a regex with {connection}); "" when no error
    notice_s: float  # from the injection to the first error from read_latest()
    resume_s: float  # from the recovery to the first new frame
    min_lost_share: float = 0.0  # the loss covers at least this share of the fault's duration
    exact_lost: int | None = None
    hold_s: float = 1.0  # how long the fault lasts before the recovery


def _restart(srv: OpenDAQServer) -> None:
    srv.stop()
    srv.start()


# A restarted server is found again by the SDK's own reconnection, which retries about once a second:
# 1.4 s measured on a quiet 2-core host, 2.03 s once with a CPU burner beside the suite; 3 s is the bound.
STREAM_FAULTS = [
    StreamFault("server killed, then restarted", OpenDAQServer.kill, OpenDAQServer.start, SourceLostError,
                re.escape(NOT_CONNECTED), notice_s=1.0, resume_s=3.0, min_lost_share=1.0),
    StreamFault("server stopped cleanly, then restarted", OpenDAQServer.stop, OpenDAQServer.start, SourceLostError,
                re.escape(NOT_CONNECTED), notice_s=1.0, resume_s=3.0, min_lost_share=1.0),
    StreamFault("server frozen (SIGSTOP), then thawed", OpenDAQServer.freeze, OpenDAQServer.thaw, SourceLostError,
                re.escape("openDAQ device '{connection}' sent no samples for ") + r"0\.[5-9] s",
                notice_s=1.0, resume_s=2.0),
    StreamFault("sample rate changed mid-stream, then back", lambda s: s.command("rate 40000"),
                lambda s: s.command("rate 20000"), StreamFormatError,
                re.escape("openDAQ signal 'PySine' of '{connection}' changed its sample rate to 40000 S/s "
                          "mid-stream; the camera is configured for 20000 S/s"), notice_s=1.0, resume_s=2.0,
                min_lost_share=0.8),  # the host times the hold; a loaded server switches late (0.886 seen)
    StreamFault("samples lost on the device (1234 skipped ticks)", lambda s: s.command("gap 1234"),
                lambda s: None, None, "", notice_s=0.0, resume_s=1.0, exact_lost=1234, hold_s=0.3),
]


@dataclass
class Monitor:
    """A second subscriber on the camera's signal that keeps every block, to check the camera's lost count
    against the device's clock."""

    sub: Any
    blocks: list[SampleBlock] = field(default_factory=list)
    stop: threading.Event = field(default_factory=threading.Event)

    def run(self) -> None:
        while not self.stop.is_set():
            try:
                self.blocks += self.sub.read(timeout=0.02)
            except Exception:  # the fault itself, reported to every subscriber
                time.sleep(0.02)

    def gaps(self) -> tuple[int, float]:
        """(samples missing by the stream index, the largest difference of one gap from the device clock's,
        in samples) over all blocks. A clock restarted out of phase leaves a fractional gap: the index takes
        the nearest whole number."""
        by_index, worst = 0, 0.0
        for a, b in pairwise(self.blocks):
            gap = b.first_index - a.end_index
            by_index += gap
            worst = max(worst, abs(gap - ((b.device_time - a.device_time) * RATE - len(a.data))))
        return by_index, worst


@contextmanager
def monitored(cam: SpectrobotCamera) -> Iterator[Monitor]:
    source = acquire_source(cam.spec, OpenDAQSource)  # the camera's own shared connection
    monitor = Monitor(source.subscribe(cam.channel, cam.channel_options, max_seconds=30.0))
    thread = threading.Thread(target=monitor.run, name="monitor")
    thread.start()
    try:
        yield monitor
    finally:
        monitor.stop.set()
        thread.join(2.0)
        source.unsubscribe(monitor.sub)
        release_source(source)


def first_error(cam: SpectrobotCamera, within_s: float) -> tuple[BaseException | None, float]:
    start = time.monotonic()
    while time.monotonic() - start < within_s:
        try:
            cam.read_latest(max_age_ms=10_000)
        except Exception as exc:
            return exc, time.monotonic() - start
        time.sleep(0.002)
    return None, time.monotonic() - start


def first_new_frame(cam: SpectrobotCamera, after: int, within_s: float) -> float:
    start = time.monotonic()
    while time.monotonic() - start < within_s + 5.0:
        try:
            cam.read_latest(max_age_ms=100)
            if cam.frame_info.frame > after:
                return time.monotonic() - start
        except (SourceLostError, StreamFormatError, TimeoutError):
            pass
        time.sleep(0.005)
    return float("inf")


def repeated_errors(cam: SpectrobotCamera, count: int) -> list[BaseException]:
    errors = []
    for _ in range(count):
        with pytest.raises(Exception) as caught:
            cam.read_latest(max_age_ms=10_000)
        errors.append(caught.value)
    return errors


@pytest.mark.parametrize("row", STREAM_FAULTS, ids=[r.name for r in STREAM_FAULTS])
def test_stream_fault(row: StreamFault, server: OpenDAQServer, clean: Leftovers) -> None:
    cam = camera(server.connection)
    cam.connect()
    try:
        with monitored(cam) as monitor:
            time.sleep(0.3)
            assert listening_sockets() == []  # a client only: no port opened here
            cam.async_read(500)
            time.sleep(0.1)  # a frame made before the fault that nobody has read yet
            lost_before = cam.frame_info.lost_samples
            row.inject(server)
            injected = time.monotonic()
            if row.error is not None:
                error, took = first_error(cam, row.notice_s + 2.0)
                assert isinstance(error, row.error), repr(error)
                pattern = row.message.replace(re.escape("{connection}"), re.escape(server.connection))
                assert re.fullmatch(pattern, str(error)), error
                assert took < row.notice_s, f"noticed after {took:.3f} s"
                print(f"{row.name}: {type(error).__name__} after {took * 1e3:.0f} ms")
                with pytest.raises(row.error):  # not the frame from before the fault
                    cam.async_read(200)
                errors = repeated_errors(cam, 200)  # a control loop polling a dead device
                assert len({id(e) for e in errors}) == len(errors), "the same exception object raised again"
                depths = {len(traceback.format_exception(e)) for e in errors}
                assert max(depths) < 60 and len(depths) == 1, depths  # bounded, not growing with each raise
                assert all(isinstance(e.__cause__, row.error) for e in errors)  # chained to the cause
            time.sleep(max(0.0, row.hold_s - (time.monotonic() - injected)))
            frame = cam.frame_info.frame
            row.recover(server)
            resumed = first_new_frame(cam, frame, row.resume_s)
            held = time.monotonic() - injected - resumed
            assert resumed < row.resume_s, f"frames resumed {resumed:.2f} s after the recovery"
            time.sleep(0.3)
        lost = cam.frame_info.lost_samples - lost_before
        by_index, off_clock = monitor.gaps()
        print(f"{row.name}: lost {lost} (each gap within {off_clock:.3f} samples of the device clock's), fault held "
              f"{held:.2f} s, frames resumed {resumed:.2f} s after the recovery")
        assert lost == by_index and off_clock <= 0.51  # every missing sample counted, on the device's clock
        if row.exact_lost is not None:
            assert lost == row.exact_lost
        assert lost >= row.min_lost_share * held * RATE
    finally:
        cam.disconnect()


# ---- the connection and its users ------------------------------------------------------------------------
def test_a_stalled_consumer_loses_exactly_what_its_buffer_dropped(server: OpenDAQServer, clean: Leftovers) -> None:
    cam = camera(server.connection)
    cam.connect()
    source = acquire_source(cam.spec, OpenDAQSource)
    try:
        stalled = source.subscribe("PySine", {}, max_seconds=0.25)  # 5000 samples of room
        lost = cam.frame_info.lost_samples
        end = stalled.read(timeout=1.0)[-1].end_index
        time.sleep(1.0)  # nobody reads it: about 0.75 s of samples overflow
        blocks = stalled.read()
        assert stalled.dropped_samples > 0.5 * RATE
        assert sum(len(b.data) for b in blocks) <= 0.25 * RATE
        # the drop is one index gap of exactly the dropped count; the device and the camera lost nothing
        assert blocks[0].first_index - end == stalled.dropped_samples
        assert all(b.first_index == a.end_index for a, b in pairwise(blocks))
        assert source.lost_samples() == 0 and cam.frame_info.lost_samples == lost
        source.unsubscribe(stalled)
    finally:
        release_source(source)
        cam.disconnect()


def test_two_cameras_on_one_signal_both_leaving_detach_its_reader(server: OpenDAQServer, clean: Leftovers) -> None:
    keeper, first, second = camera(server.connection), camera(server.connection, "AI0"), camera(server.connection,
                                                                                                 "AI0")
    keeper.connect()
    try:
        first.connect()
        second.connect()
        source = keeper._source
        ai0 = next(s for s in source._device.get_signals_recursive() if s.local_id == "AI0")
        assert len(ai0.connections) == 1  # one reader for both cameras
        first.disconnect()
        assert len(ai0.connections) == 1  # the other camera still reads it
        second.disconnect()
        assert len(ai0.connections) == 0  # the SDK's signal has no reader left
        assert [c.name for c in source._channels.values()] == ["PySine"]
        assert_shows_the_sine(keeper.read(), RATE, PY_SINE_HZ, **WINDOW)  # the keeper's stream goes on
    finally:
        for cam in (keeper, first, second):
            if cam.is_connected:
                cam.disconnect()


@pytest.mark.slow
@pytest.mark.timeout(300, method="thread")
def test_a_thousand_connect_disconnect_cycles_keep_fds_and_threads_flat(server: OpenDAQServer,
                                                                        clean: Leftovers) -> None:
    config = OpenDAQSourceConfig(connection=server.connection, channel="PySine", sample_rate=RATE)

    def cycle() -> None:
        source = acquire_source(config.spec(), OpenDAQSource)
        try:
            source.unsubscribe(source.subscribe(config.channel, config.channel_options()))
        finally:
            release_source(source)

    cycle()  # the first one adds the device to the Instance; the others reuse it
    time.sleep(0.5)  # the SDK's worker threads of that first connect settle
    fds, natives = open_fds(), native_threads()
    for _ in range(999):
        cycle()
    # a thread the SDK is still retiring may linger for a moment (seen once in CI: 31 -> 32); a leak stays
    deadline = time.monotonic() + 2.0
    while (open_fds(), native_threads()) != (fds, natives) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert (open_fds(), native_threads()) == (fds, natives)  # SDK 3.40.3 remove/add would leak 3 fds a cycle
    assert kept_devices() == {server.connection: 0}


def test_a_kept_device_whose_server_restarted_while_idle_connects_again(server: OpenDAQServer,
                                                                       clean: Leftovers) -> None:
    cam = camera(server.connection)
    cam.connect()
    cam.disconnect()
    assert kept_devices() == {server.connection: 0}
    server.kill()
    server.start()
    start = time.monotonic()
    cam.connect()
    try:
        assert time.monotonic() - start < 3.0
        assert_shows_the_sine(cam.read(), RATE, PY_SINE_HZ, **WINDOW)  # the restarted server's stream
    finally:
        cam.disconnect()


def test_a_kept_device_seen_up_just_before_its_server_died_fails_as_a_connection_error(
        server: OpenDAQServer, clean: Leftovers, monkeypatch: pytest.MonkeyPatch) -> None:
    # the race of a loaded host: the pool checks the kept device (still Connected), the server dies, and the
    # rate write meets the dead link; that is a lost connection, not a refused setting
    from spectrobot_lerobot.sources import opendaq, opendaq_pool

    cam = camera(server.connection)
    cam.connect()
    cam.disconnect()
    server.kill()
    # the device's status still says Connected, for the pool's check and for the source's after the failed
    # write (on a loaded host it lags behind the kill: stop 35's run saw "refused GlobalSampleRate")
    monkeypatch.setattr(opendaq_pool, "device_connected", lambda device: True)
    monkeypatch.setattr(opendaq, "device_connected", lambda device: True)
    start = time.monotonic()
    with pytest.raises(SourceConnectionError) as caught:
        cam.connect()
    assert time.monotonic() - start < 5.0
    assert str(caught.value) == _no_device().format(connection=server.connection)
    assert kept_devices() == {}
    monkeypatch.undo()
    server.start()  # for the leftovers check and the fixture's stop


def test_a_kept_device_whose_server_is_gone_fails_to_connect_in_time(server: OpenDAQServer,
                                                                     clean: Leftovers) -> None:
    cam = camera(server.connection)
    cam.connect()
    cam.disconnect()
    server.kill()
    start = time.monotonic()
    with pytest.raises(SourceConnectionError) as caught:
        cam.connect()
    assert time.monotonic() - start < 2.0
    assert str(caught.value) == _no_device().format(connection=server.connection)
    assert kept_devices() == {}  # the dead one was removed, not kept
    server.start()  # for the leftovers check and the fixture's stop

