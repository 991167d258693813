"""A real openDAQ server for the tests and the benchmark: the reference device plus a Python signal.

Run as `python tests/opendaq/server.py [options]` inside a private network namespace. It hosts
`daqref://device0` (properties set from the options) and, under the root device, a signal `PySine`
whose samples are generated here: a sine of known frequency and amplitude on a linear int64 time
domain (1 us ticks), paced by the wall clock. It serves both over the native protocol (daq.nd://) on
127.0.0.1, prints READY when clients may connect, and exits cleanly on SIGTERM or SIGINT.

Commands on stdin steer the Python signal while it streams (one per line):
  rate <S/s>     change its sample rate (the client sees a data-descriptor change)
  unit <symbol>  change its unit (another descriptor change)
  gap <n>        skip n samples: the next packet's ticks jump, as when a device loses data
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time

import numpy as np
import opendaq

TICKS_PER_SECOND = 1_000_000  # 1 us ticks, as the reference device uses
PACKET_SECONDS = 0.01


def parse_args() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--port", type=int, default=7420, help="native protocol port")
    p.add_argument("--channels", type=int, default=2, help="reference device channels")
    p.add_argument("--rate", type=float, default=20_000.0, help="reference device GlobalSampleRate")
    p.add_argument("--waveform", type=int, default=0, help="reference channels' Waveform (0 sine)")
    p.add_argument("--frequency", type=float, default=1_000.0, help="reference channels' Frequency, Hz")
    p.add_argument("--amplitude", type=float, default=1.0, help="reference channels' Amplitude")
    p.add_argument("--noise", type=float, default=0.0, help="reference channels' NoiseAmplitude")
    p.add_argument("--py-rate", type=float, default=0.0, help="Python signal rate, S/s (0: none)")
    p.add_argument("--py-frequency", type=float, default=3_000.0)
    p.add_argument("--py-amplitude", type=float, default=1.0)
    return p.parse_args()


def setup_reference(instance, args: argparse.Namespace):
    config = instance.create_default_add_device_config()
    ref_config = config.get_property_value("Device").get_property_value("daqref")
    ref_config.set_property_value("NumberOfChannels", args.channels)
    device = instance.add_device("daqref://device0", config)
    device.set_property_value("GlobalSampleRate", args.rate)
    for channel in device.get_channels():
        channel.set_property_value("Waveform", args.waveform)
        channel.set_property_value("Frequency", args.frequency)
        channel.set_property_value("Amplitude", args.amplitude)
        channel.set_property_value("NoiseAmplitude", args.noise)
    return device


class PythonSine:
    """A value signal and its domain signal, owned by the root device, fed from a thread."""

    def __init__(self, instance, rate: float, frequency: float, amplitude: float) -> None:
        self.rate = rate
        self.frequency = frequency
        self.amplitude = amplitude
        self.unit = "V"
        self.skip = 0
        self.lock = threading.Lock()
        self.stop = threading.Event()
        root = instance.root_device
        folder = opendaq.IFolderConfig.cast_from(root.get_item("Sig"))
        context = instance.context
        # parent = the folder the signals live in, so that their global ids are the ones the streaming
        # server announces; the SDK's signal descriptor is write-only from Python: keep our own copies to build packets
        self.domain_descriptor = self._domain_descriptor()
        self.value_descriptor = self._value_descriptor()
        self.domain = opendaq.SignalWithDescriptor(context, self.domain_descriptor, folder, "PyTime", None)
        self.value = opendaq.SignalWithDescriptor(context, self.value_descriptor, folder, "PySine", None)
        self.value.domain_signal = self.domain
        folder.add_item(self.domain)
        folder.add_item(self.value)
        self.thread = threading.Thread(target=self._run, name="py-sine", daemon=True)

    def _domain_descriptor(self):
        b = opendaq.DataDescriptorBuilder()
        b.sample_type = opendaq.SampleType.Int64
        b.tick_resolution = opendaq.Ratio(1, TICKS_PER_SECOND)
        b.rule = opendaq.LinearDataRule(round(TICKS_PER_SECOND / self.rate), 0)
        b.unit = opendaq.Unit(-1, "s", "seconds", "time")
        b.origin = "1970-01-01T00:00:00Z"
        return b.build()

    def _value_descriptor(self):
        b = opendaq.DataDescriptorBuilder()
        b.sample_type = opendaq.SampleType.Float64
        b.unit = opendaq.Unit(-1, self.unit, self.unit, "")
        b.name = "PySine"
        return b.build()

    def command(self, line: str) -> None:
        word, _, arg = line.strip().partition(" ")
        with self.lock:
            if word == "rate":
                self.rate = float(arg)
                self.domain_descriptor = self._domain_descriptor()
                self.domain.descriptor = self.domain_descriptor
            elif word == "unit":
                self.unit = arg
                self.value_descriptor = self._value_descriptor()
                self.value.descriptor = self.value_descriptor
            elif word == "gap":
                self.skip += int(arg)
        print(f"OK {line.strip()}", flush=True)

    def _run(self) -> None:
        start = time.monotonic()
        sent = 0  # samples sent (plus skipped) since start, at the current rate
        ticks = int(time.time() * TICKS_PER_SECOND)
        rate = self.rate
        while not self.stop.wait(PACKET_SECONDS):
            with self.lock:
                if rate != self.rate:  # restart the pacing at the new rate
                    rate, start, sent = self.rate, time.monotonic(), 0
                if self.skip:  # samples lost on the way: the clock jumps, the flow goes on
                    ticks += self.skip * round(TICKS_PER_SECOND / rate)
                    self.skip = 0
                n = int((time.monotonic() - start) * rate) - sent
                if n <= 0:
                    continue
                delta = round(TICKS_PER_SECOND / rate)
                t = (ticks + delta * np.arange(n)) / TICKS_PER_SECOND
                samples = self.amplitude * np.sin(2 * np.pi * self.frequency * t)
                domain_packet = opendaq.DataPacket(self.domain_descriptor, n, ticks)
                packet = opendaq.DataPacketWithDomain(domain_packet, self.value_descriptor, n, 0)
                np.frombuffer(packet.data, dtype=np.float64)[:] = samples
                self.value.send_packet(packet)
                self.domain.send_packet(domain_packet)  # the domain signal streams its own packets
                ticks += n * delta
                sent += n


def die_with_parent() -> None:
    """Linux: get SIGTERM when the process that started us dies, so no server outlives its test."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except OSError:
        pass


def main() -> int:
    args = parse_args()
    die_with_parent()
    instance = opendaq.Instance()
    setup_reference(instance, args)
    sine = None
    if args.py_rate > 0:
        sine = PythonSine(instance, args.py_rate, args.py_frequency, args.py_amplitude)
        sine.thread.start()
    server_type = instance.available_server_types["OpenDAQNativeStreaming"]
    server_config = opendaq.IComponentType.cast_from(server_type).create_default_config()
    server_config.set_property_value("NativeStreamingPort", args.port)
    instance.add_server("OpenDAQNativeStreaming", server_config)

    stop = threading.Event()
    for signum in (signal.SIGTERM, signal.SIGINT):
        signal.signal(signum, lambda *_: stop.set())
    if sine is not None:
        threading.Thread(target=_read_commands, args=(sine,), daemon=True).start()
    print("READY", flush=True)
    stop.wait()
    if sine is not None:
        sine.stop.set()
        sine.thread.join(1.0)
    return 0


def _read_commands(sine: PythonSine) -> None:
    for line in sys.stdin:
        if line.strip():
            sine.command(line)


if __name__ == "__main__":
    sys.exit(main())
