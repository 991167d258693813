"""Any openDAQ device as a tactile source (the paper's Dewesoft IOLITE chain), via the official SDK.

One `OpenDAQSource` is one device connection (`connection` = any openDAQ connection string). All
sources of a process share one openDAQ Instance, reference counted. Each subscribed channel has one
`StreamReader` (float64 values, int64 domain ticks, `skip_events=False`) drained on every poll (in reads
of at most MAX_READ_S), so the SDK's unbounded reader queues never grow.

Timing comes from the signal's domain descriptor only: sample rate = 1 / (linear-rule delta * tick
resolution). A block's `first_index` is (first tick - origin tick) / delta, so lost samples appear as a
jump in the index, and `device_time` is ticks * resolution (seconds since the domain's origin).

Faults: a data-descriptor change that alters the rate puts that channel into a `StreamFormatError`
until the rate is right again; a lost device (connection status not Connected, or no samples for
`STALL_S`) raises `SourceLostError` from `_poll` while openDAQ reconnects on its own; frames resume
when it does, the gap counted from the ticks. Every failure is reported as a new exception object, so
no traceback grows while a fault lasts.

Device connections are kept: the last camera leaving a device drops its readers but leaves the device
in the shared Instance for the next connect (opendaq_pool.py, with SDK 3.40.3's fd leak that this avoids).
"""

from __future__ import annotations

import logging
import os
import re
import threading
import time
from collections.abc import Hashable, Mapping
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

import numpy as np

from ..errors import SourceConfigError, SourceConnectionError, SourceLostError, StreamFormatError
from . import opendaq_properties as props
from .base import DEFAULT_SAMPLE_RATE, ChannelInfo, Source, SourceConfig, SourceSpec, rates_differ
from .opendaq_pool import (
    INSTALL_HINT,
    close_device,
    close_idle_devices,
    device_connected,
    kept_devices,
    open_device,
    sdk,
    shared_instance,
)

log = logging.getLogger(__name__)

STALL_S = 0.5  # no samples for this long while streaming: the device is lost
#: While samples flow the link is up; its status (~0.1 ms of SDK calls) is read only this often then,
#: and on every poll that brought nothing.
STATUS_CHECK_S = 0.25
#: Largest read, in seconds of samples: a backlog (the client stalled) arrives as several blocks of
#: the usual size instead of one huge array, which would grow the heap for good (glibc keeps it).
MAX_READ_S = 0.05
START_GRACE_S = 2.0  # time a fresh channel gets for its first samples
RATE_SETTLE_S = 0.8  # after writing the rate, how long the descriptor may take to follow
#: Device-level properties that hold the acquisition rate, tried in this order.
RATE_PROPERTIES = ("SampleRate", "GlobalSampleRate", "AcquisitionRate")
#: Extra connection strings `find()` probes besides discovery (comma separated).
FIND_ENV = "SPECTROBOT_OPENDAQ_CONNECTIONS"
#: Discovered devices `find()` opens to list their signals (audio cards and the like are skipped: an
#: audio device may block when opened, and it is no vibration sensor chain).
FIND_PREFIXES = ("daq.nd", "daq.ns", "daq.lt", "daq.ws", "daq.opcua", "daqref")
FIND_TIMEOUT_S = 5.0
CONNECTION_EXAMPLES = "'daq.nd://192.168.1.20', 'daq.ns://192.168.1.20:7420' or 'daqref://device0'"
_CONNECTION_RE = re.compile(r"^[A-Za-z][A-Za-z0-9.+-]*://[^\s]+$")


# ---- descriptors --------------------------------------------------------------------------------
@dataclass(frozen=True)
class DomainTiming:
    """What a linear int64 time domain says: sample spacing in ticks and seconds per tick."""

    delta: int
    resolution: Fraction  # seconds per tick

    @property
    def sample_rate(self) -> float:
        return float(1 / (self.delta * self.resolution))

    def seconds(self, ticks: int) -> float:
        """`ticks` in seconds, correctly rounded (int true division), without Fraction's overhead."""
        return ticks * self.resolution.numerator / self.resolution.denominator


def domain_timing(descriptor: Any) -> DomainTiming | None:
    """The timing of a domain descriptor, or None when it is not (yet) a linear time domain."""
    if descriptor is None:
        return None
    rule, resolution = descriptor.rule, descriptor.tick_resolution
    if rule is None or resolution is None or "Linear" not in str(rule.type):
        return None
    delta = int(rule.parameters["delta"])
    if delta <= 0 or resolution.numerator <= 0:
        return None
    return DomainTiming(delta, Fraction(int(resolution.numerator), int(resolution.denominator)))


def _unit_symbol(descriptor: Any) -> str:
    unit = descriptor.unit if descriptor is not None else None
    return str(unit.symbol) if unit is not None and unit.symbol else ""


def _event_descriptor(packet: Any, name: str) -> Any:
    """A descriptor carried by a DATA_DESCRIPTOR_CHANGED event (None: that one did not change)."""
    params = packet.parameters
    value = params[name] if name in list(params.keys()) else None
    if value is None:
        return None
    daq = sdk()
    return daq.IDataDescriptor.cast_from(value) if daq.IDataDescriptor.can_cast_from(value) else None


# ---- the config ----------------------------------------------------------------------------------
@SourceConfig.register_subclass("opendaq")
@dataclass(kw_only=True)
class OpenDAQSourceConfig(SourceConfig):
    """`source: {type: opendaq, connection: ...}`: any openDAQ device (the paper's Dewesoft IOLITE)."""

    connection: str = ""  # an openDAQ connection string, e.g. daq.nd://192.168.1.20
    # which signal: its local id (AI0), its name, its channel's name, a global-id tail, or an index
    channel: int | str = 0
    channel_properties: dict[str, Any] = field(default_factory=dict)  # written to the signal's channel
    device_properties: dict[str, Any] = field(default_factory=dict)  # written to the device

    backend = "spectrobot_lerobot.sources.opendaq:OpenDAQSource"
    install_hint = INSTALL_HINT
    nothing_found = ("discovery found no openDAQ device (same network? mDNS allowed? name one: "
                     "SPECTROBOT_OPENDAQ_CONNECTIONS=daq.nd://HOST)")
    address_field = "connection"

    def problems(self) -> list[str]:
        problems = super().problems()
        if not isinstance(self.connection, str) or not _CONNECTION_RE.match(self.connection.strip()):
            problems.append(f"source.connection={self.connection!r} is invalid for source type 'opendaq': give an "
                            f"openDAQ connection string such as {CONNECTION_EXAMPLES}")
        for name in ("channel_properties", "device_properties"):
            value = getattr(self, name)
            if not isinstance(value, Mapping) or not all(isinstance(k, str) and k for k in value):
                problems.append(f"source.{name}={value!r} is invalid for source type 'opendaq': give a mapping "
                                "of property name to value, e.g. {Range: '10 V'}")
        return problems

    def spec(self) -> SourceSpec:
        options = {"sample_rate": float(self.sample_rate), "device_properties": _freeze(self.device_properties)}
        return SourceSpec("opendaq", self.connection.strip(), options)

    def channel_options(self) -> dict[str, Any]:
        return {"channel_properties": dict(self.channel_properties)}


# ---- per-channel state --------------------------------------------------------------------------
@dataclass
class _Channel:
    key: str  # the signal's global id
    name: str
    signal: Any
    reader: Any
    timing: DomainTiming
    unit: str
    origin: int | None = None  # tick of index 0, fixed by the first sample
    next_index: int | None = None
    lost_samples: int = 0
    #: why the stream is unusable now (a rate change), or None; each report is a new StreamFormatError
    format_problem: str | None = None

    @property
    def max_read(self) -> int:
        """Samples per read_with_domain call, see MAX_READ_S."""
        return max(1, round(MAX_READ_S * self.timing.sample_rate))


class OpenDAQSource(Source):
    """One openDAQ device connection; cameras subscribe to its signals."""

    type = "opendaq"
    poll_interval_s = 0.03

    # ---- lifecycle ---------------------------------------------------------------------------
    def __init__(self, spec: SourceSpec) -> None:
        super().__init__(spec)
        self.connection = spec.address
        self.sample_rate = float(spec.options.get("sample_rate", DEFAULT_SAMPLE_RATE))
        self._device: Any = None
        self._channels: dict[str, _Channel] = {}
        self._rate_written = False
        self._last_samples = time.monotonic()
        self._last_status_check = 0.0

    def _connect(self) -> None:
        device_properties = dict(self.spec.options.get("device_properties") or ())
        for fresh in (False, True):
            kept = not fresh and self.connection in kept_devices()
            self._device = self._open_device()
            try:
                self._apply_device_properties(device_properties)
                self._write_rate(device_properties)
                return
            except SourceConfigError as exc:
                # A kept device whose server went away after the pool checked it meets a dead link, not a
                # refusal: drop it and connect afresh, where a dead server fails to open and a real refusal
                # is refused again. Its status may still say Connected (it lags on a loaded host), so a
                # write the kept device refused counts as a dead link too.
                refused = isinstance(exc, props.WriteRefusedError)
                stale = not fresh and (not device_connected(self._device) or (kept and refused))
                self._disconnect()
                if not stale:
                    raise
                close_idle_devices(self.connection)
            except BaseException:
                self._disconnect()
                raise

    def _open_device(self) -> Any:
        try:
            return open_device(self.connection)
        except RuntimeError as exc:
            daq = sdk()
            prefixes = sorted(str(daq.IDeviceType.cast_from(t).connection_string_prefix) + "://"
                              for t in shared_instance().available_device_types.values())
            raise SourceConnectionError(
                f"openDAQ could not open connection={self.connection!r}: {exc}. Is the device on and "
                f"reachable? Prefixes this installation understands: {', '.join(prefixes)}") from None

    def _disconnect(self) -> None:
        with self._lock:
            channels, self._channels = list(self._channels.values()), {}
        for channel in channels:
            channel.reader = None  # dropping the reader disconnects it from the signal
        if self._device is not None:
            self._device = None
            close_device(self.connection)  # kept, idle, for the next connect (see the module doc)

    # ---- device-wide settings ----------------------------------------------------------------
    def _devices(self) -> list[Any]:
        """The connected device and every device below it (a gateway's root holds the real ones)."""
        return [self._device, *self._device.get_devices(sdk().RecursiveSearchFilter(sdk().AnySearchFilter()))]

    def _owner_of(self, name: str) -> Any | None:
        return next((d for d in self._devices() if props.has_path(d, name)), None)

    def _apply_device_properties(self, values: Mapping[str, Any]) -> None:
        for name, value in values.items():
            owner = self._owner_of(name)
            if owner is None:
                offered = {str(d.local_id): props.visible_names(d) for d in self._devices()}
                raise SourceConfigError(f"device_properties: {name!r} is not a property of the openDAQ "
                                        f"device at {self.connection!r}; allowed: {offered}")
            props.apply(owner, {name: value}, "device_properties", f"device {owner.local_id!r}")

    def _write_rate(self, device_properties: Mapping[str, Any]) -> None:
        """Write `sample_rate` to the device's rate property when it has a writable one."""
        if any(name.split(".")[-1] in RATE_PROPERTIES for name in device_properties):
            self._rate_written = True  # the user set it explicitly
            return
        for name in RATE_PROPERTIES:
            owner = self._owner_of(name)
            if owner is None or bool(owner.get_property(name).read_only):
                continue
            prop = owner.get_property(name)
            value: Any = self.sample_rate
            labels = props.selection_labels(prop)
            if labels is not None:
                value = self._rate_choice(prop, labels)
            elif "ctInt" in str(prop.value_type):
                value = round(self.sample_rate)
            props.apply(owner, {name: value}, "sample_rate", f"device {owner.local_id!r}")
            self._rate_written = True
            return

    def _rate_choice(self, prop: Any, labels: list[str] | dict[int, str]) -> int:
        items = dict(labels) if isinstance(labels, dict) else dict(enumerate(labels))
        for index, label in items.items():
            number = props.number_in_label(label)
            if number is not None and not rates_differ(number, self.sample_rate):
                return index
        raise SourceConfigError(f"sample_rate={self.sample_rate:g} is not offered by the openDAQ device at "
                                f"{self.connection!r}; {prop.name} allows: {list(items.values())}")

    # ---- channels ----------------------------------------------------------------------------
    def _value_signals(self) -> list[Any]:
        """Public signals that carry samples on a domain (time) signal, in the device's order."""
        return [s for s in self._device.get_signals_recursive()
                if s.public and s.domain_signal is not None]

    def _find_signal(self, channel: str | int) -> Any:
        signals = self._value_signals()
        if isinstance(channel, int) or (isinstance(channel, str) and channel.isdigit()):
            index = int(channel)
            if 0 <= index < len(signals):
                return signals[index]
        else:
            owners = self._channel_owners()
            for matches in (
                [s for s in signals if s.local_id == channel],
                [s for s in signals if s.name == channel],
                [s for s in signals if (c := owners.get(s.global_id)) is not None and channel in (c.local_id, c.name)],
                [s for s in signals if s.global_id.endswith("/" + channel.lstrip("/"))],
            ):
                if len(matches) == 1:
                    return matches[0]
                if len(matches) > 1:
                    raise SourceConfigError(
                        f"channel={channel!r} matches several signals of the openDAQ device at "
                        f"{self.connection!r}: {[s.global_id for s in matches]}; give more of the global id")
        raise SourceConfigError(f"channel={channel!r} is not a signal of the openDAQ device at "
                                f"{self.connection!r}; allowed: {self._signal_list(signals)}")

    def _signal_list(self, signals: list[Any]) -> str:
        owners = self._channel_owners()
        entries = []
        for index, s in enumerate(signals):
            owner = owners.get(s.global_id)
            entries.append(f"{index}: {s.local_id!r}" + (f" (channel {owner.local_id!r})" if owner else ""))
        return ", ".join(entries) or "none (the device publishes no sampled signals)"

    def _channel_owners(self) -> dict[str, Any]:
        """Signal global id -> the openDAQ channel (IChannel) that produces it."""
        owners = {}
        for channel in self._device.get_channels_recursive():
            for s in channel.get_signals_recursive():
                owners[s.global_id] = channel
        return owners

    def _add_channel(self, channel: str | int, options: Mapping[str, Any]) -> ChannelInfo:
        signal = self._find_signal(channel)
        channel_properties = dict(options.get("channel_properties") or {})
        if channel_properties:
            self._apply_channel_properties(signal, channel_properties)
        key = str(signal.global_id)
        existing = self._channels.get(key)
        if existing is not None:  # another camera on this signal: the base class counts its subscribers
            return self._info(existing)
        timing = self._wait_for_rate(signal)
        daq = sdk()
        reader = daq.StreamReader(signal, value_type=daq.SampleType.Float64,
                                  domain_type=daq.SampleType.Int64, skip_events=False)
        state = _Channel(key, str(signal.local_id), signal, reader, timing, _unit_symbol(signal.descriptor))
        self._channels[key] = state
        self._last_samples = time.monotonic() + START_GRACE_S
        return self._info(state)

    def _info(self, state: _Channel) -> ChannelInfo:
        return ChannelInfo(key=state.key, name=state.name, sample_rate=state.timing.sample_rate, unit=state.unit)

    def _apply_channel_properties(self, signal: Any, values: Mapping[str, Any]) -> None:
        owner = self._channel_owners().get(signal.global_id)
        if owner is None:
            raise SourceConfigError(f"channel_properties: signal {signal.local_id!r} of {self.connection!r} "
                                    "belongs to no openDAQ channel, so there is nothing to set them on")
        props.apply(owner, values, "channel_properties", f"channel {owner.local_id!r}")

    def _wait_for_rate(self, signal: Any) -> DomainTiming:
        """The signal's timing, once it agrees with `sample_rate` (a rate just written may lag)."""
        deadline = time.monotonic() + (RATE_SETTLE_S if self._rate_written else 0.3)
        while True:
            timing = domain_timing(signal.domain_signal.descriptor)
            if timing is not None and not rates_differ(timing.sample_rate, self.sample_rate):
                return timing
            if time.monotonic() >= deadline or self.stopping:
                break
            time.sleep(0.05)
        if timing is None:
            raise SourceConfigError(f"signal {signal.local_id!r} of {self.connection!r} has no linear time "
                                    "domain (tick resolution and delta); only evenly sampled signals can be "
                                    "shown as a spectrogram")
        raise SourceConfigError(
            f"sample_rate={self.sample_rate:g} S/s does not match signal {signal.local_id!r} of "
            f"{self.connection!r}, which delivers {timing.sample_rate:g} S/s (from its domain descriptor); "
            "set sample_rate to the device's rate or set the device's rate property")

    def _remove_channel(self, key: Hashable) -> None:
        """The last subscriber of `key` left (the base class keeps the count): detach its reader."""
        state = self._channels.pop(str(key), None)
        if state is not None:
            state.reader = None  # dropping the reader disconnects it from the signal

    # ---- the reader thread -------------------------------------------------------------------
    def _poll(self) -> None:
        with self._lock:
            channels = list(self._channels.values())
        got = sum(self._drain(state) for state in channels)
        now = time.monotonic()
        if got:
            self._last_samples = now
        problem = None
        if not got or now - self._last_status_check >= STATUS_CHECK_S:
            self._last_status_check = now
            problem = self._connection_problem()
        if channels and problem and now - self._last_samples > 2 * self.poll_interval_s:
            raise SourceLostError(f"openDAQ device {self.connection!r} is not connected ({problem}); "
                                  "openDAQ keeps reconnecting")  # a new error per poll: no traceback grows
        if channels and now - self._last_samples > STALL_S:
            raise SourceLostError(f"openDAQ device {self.connection!r} sent no samples for "
                                  f"{now - self._last_samples:.1f} s")
        self._stop.wait(self.poll_interval_s)

    def _connection_problem(self) -> str | None:
        try:
            statuses = self._device.connection_status_container.statuses
            bad = {str(k): str(v.name) for k, v in statuses.items() if str(v.name) != "Connected"}
        except RuntimeError as exc:
            return str(exc)
        return ", ".join(f"{k}={v}" for k, v in bad.items()) or None

    def _drain(self, state: _Channel) -> int:
        """Read everything queued for one channel; returns how many samples arrived.

        `available_count` stops at the next event, so a read of all of it normally empties the queue
        in two SDK calls; an event behind those samples is picked up by the next poll. With nothing
        available a 1-sample read still runs: that is how a pending event is seen."""
        reader, status_event = state.reader, sdk().ReadStatus.Event
        if reader is None:
            return 0
        received = 0
        while True:
            available = int(reader.available_count)
            wanted = min(max(available, 1), state.max_read)
            values, ticks, status = reader.read_with_domain(wanted, 0, return_status=True)
            if len(values):
                received += len(values)
                self._deliver(state, values, ticks)
            if status.read_status == status_event:
                self._on_event(state, status.event_packet)
                continue
            if len(values) < wanted or available <= wanted:
                return received

    def _on_event(self, state: _Channel, packet: Any) -> None:
        if packet is None:
            return
        if packet.event_id == "DATA_DESCRIPTOR_CHANGED":
            value_descriptor = _event_descriptor(packet, "DataDescriptor")
            if value_descriptor is not None:
                unit = _unit_symbol(value_descriptor)
                if unit != state.unit:
                    log.warning("%s %s: unit changed from %r to %r", self.connection, state.name, state.unit, unit)
                    state.unit = unit
            timing = domain_timing(_event_descriptor(packet, "DomainDataDescriptor"))
            if timing is not None:
                self._on_timing(state, timing)
        elif packet.event_id == "IMPLICIT_DOMAIN_GAP_DETECTED":
            log.debug("%s %s: the device reports a gap", self.connection, state.name)

    def _on_timing(self, state: _Channel, timing: DomainTiming) -> None:
        if rates_differ(timing.sample_rate, self.sample_rate):
            state.format_problem = (
                f"openDAQ signal {state.name!r} of {self.connection!r} changed its sample rate to "
                f"{timing.sample_rate:g} S/s mid-stream; the camera is configured for {self.sample_rate:g} S/s")
            log.warning("%s", state.format_problem)
            self._fail_channel(state)
            return
        if timing.resolution != state.timing.resolution:
            state.origin = None  # new tick unit: continue the index from where it was
        if state.format_problem is not None:
            log.info("%s %s: back at %g S/s", self.connection, state.name, timing.sample_rate)
        state.timing, state.format_problem = timing, None

    def _fail_channel(self, state: _Channel) -> None:
        """Report the channel's format problem to its subscribers, as a new exception each time (one
        stored and re-raised would collect a traceback entry per raise for as long as the fault lasts)."""
        with self._lock:
            subs = list(self._subs.get(state.key, ()))
        for sub in subs:
            sub.fail(StreamFormatError(state.format_problem))

    def _deliver(self, state: _Channel, values: np.ndarray, ticks: np.ndarray) -> None:
        """Publish samples, split wherever the ticks are not evenly spaced (a gap inside a read)."""
        if state.format_problem is not None:
            self._fail_channel(state)  # never mix two rates into one image
            return
        delta = state.timing.delta
        first, last = int(ticks[0]), int(ticks[-1])
        if last - first == (len(ticks) - 1) * delta:  # evenly spaced end to end: one block, no diff
            self._publish_part(state, values, first)  # (a gap and a step back cancelling exactly in
            return  # one read would need a device restart landing on the very tick: not a case)
        breaks = np.flatnonzero(np.diff(ticks) != delta) + 1
        for part_values, part_ticks in zip(np.split(values, breaks), np.split(ticks, breaks), strict=True):
            self._publish_part(state, part_values, int(part_ticks[0]))

    def _publish_part(self, state: _Channel, values: np.ndarray, first_tick: int) -> None:
        delta = state.timing.delta
        if state.origin is None:
            state.origin = first_tick - (state.next_index or 0) * delta
        offset = first_tick - state.origin
        # the nearest sample slot: a restarted device's clock need not keep the old one's phase
        index = (2 * offset + delta) // (2 * delta)
        if index * delta != offset:
            state.origin = first_tick - index * delta  # go on in the new phase
        if state.next_index is not None and index != state.next_index:
            if index > state.next_index:
                state.lost_samples += index - state.next_index
                log.info("%s %s: %d samples lost", self.connection, state.name, index - state.next_index)
            else:  # the device clock went back (device restarted): continue the index, count nothing
                log.warning("%s %s: time went back by %d samples", self.connection, state.name,
                            state.next_index - index)
                state.origin = first_tick - state.next_index * delta
                index = state.next_index
        device_time = state.timing.seconds(first_tick)
        self._publish(state.key, values, index, device_time, state.timing.sample_rate)
        state.next_index = index + len(values)

    # ---- diagnostics ---------------------------------------------------------------------------
    def lost_samples(self, channel: Hashable | None = None) -> int:
        """Samples the device lost (gaps in the ticks), for one channel key or summed over all."""
        with self._lock:
            states = list(self._channels.values())
        return sum(s.lost_samples for s in states if channel is None or s.key == channel)

    # ---- discovery -----------------------------------------------------------------------------
    @classmethod
    def find(cls, connections: list[str] | None = None) -> list[dict[str, Any]]:
        """Reachable openDAQ devices (discovery plus `connections` and $SPECTROBOT_OPENDAQ_CONNECTIONS)
        and their sampled signals, each with a ready camera config."""
        instance = shared_instance()  # SourceSdkMissingError without the SDK: the finder says so
        targets = list(connections or [])
        targets += [c.strip() for c in os.environ.get(FIND_ENV, "").split(",") if c.strip()]
        try:
            targets += [str(info.connection_string) for info in instance.available_devices]
        except RuntimeError as exc:
            log.debug("openDAQ discovery failed: %s", exc)
        found: list[dict[str, Any]] = []
        for connection in dict.fromkeys(targets):
            if connection.split("://", 1)[0] in FIND_PREFIXES:
                found += cls._describe_with_timeout(connection)
        return found

    @classmethod
    def _describe_with_timeout(cls, connection: str) -> list[dict[str, Any]]:
        """`_describe_device` on a helper thread: a device that never answers costs FIND_TIMEOUT_S."""
        result: list[list[dict[str, Any]]] = []
        worker = threading.Thread(target=lambda: result.append(cls._describe_device(connection)),
                                  name=f"spectrobot-find {connection}", daemon=True)
        worker.start()
        worker.join(FIND_TIMEOUT_S)
        if not result:
            log.info("openDAQ %s did not answer within %.0f s; skipped", connection, FIND_TIMEOUT_S)
        return result[0] if result else []

    @classmethod
    def _describe_device(cls, connection: str) -> list[dict[str, Any]]:
        try:  # shares the device with a camera streaming from it, and keeps it for the camera to come
            device = open_device(connection)
        except RuntimeError as exc:
            log.debug("openDAQ %s: %s", connection, exc)
            return []
        try:
            entries = []
            signals = [s for s in device.get_signals_recursive() if s.public and s.domain_signal is not None]
            for s in signals:
                timing = domain_timing(s.domain_signal.descriptor)
                rate = round(timing.sample_rate, 6) if timing else None
                source = {"type": "opendaq", "connection": connection, "channel": str(s.local_id)}
                if rate:
                    source["sample_rate"] = rate
                entries.append({"id": f"{connection}#{s.local_id}", "name": f"{device.name} {s.name}",
                                "connection": connection, "channel": str(s.local_id), "global_id": str(s.global_id),
                                "sample_rate": rate, "unit": _unit_symbol(s.descriptor), "settings": source})
            return entries
        finally:
            close_device(connection)


def _freeze(value: Any) -> Any:
    """A hashable, comparable copy of a settings value (mappings -> sorted tuples of pairs)."""
    if isinstance(value, Mapping):
        return tuple(sorted((str(k), _freeze(v)) for k, v in value.items()))
    if isinstance(value, list | tuple):
        return tuple(_freeze(v) for v in value)
    return value
