"""Test helpers for the sound-card tests: a temporary HOME whose ALSA config defines real PCMs, a private
PulseAudio server, and PulseAudio modules that play a known tone. The fixtures are in conftest.py beside
this; tests import the helpers from here (a module name of its own: `conftest` is ambiguous between
test folders)."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import time
from pathlib import Path

import numpy as np

from spectrobot_lerobot.sources import portaudio

PULSE_BIN = shutil.which("pulseaudio")
PULSE_PLUGIN = Path("/usr/lib/x86_64-linux-gnu/alsa-lib/libasound_module_pcm_pulse.so")


class AlsaHome:
    """A temporary HOME with an `.asoundrc` the test writes PCM definitions into."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.pcms: dict[str, str] = {}

    def add(self, name: str, body: str) -> None:
        self.pcms[name] = body
        text = "".join(f"pcm.{n} {{\n{b}\n}}\n" for n, b in self.pcms.items())
        (self.root / ".asoundrc").write_text(text)

    def add_file_source(self, name: str, samples: np.ndarray) -> Path:
        """A capture PCM that delivers `samples` ((frames, channels) float32) exactly, then repeats its tail."""
        path = self.root / f"{name}.f32"
        np.ascontiguousarray(samples, dtype="<f4").tofile(path)
        self.add(name, f'  type file\n  slave.pcm {{ type null }}\n  file "/dev/null"\n  infile "{path}"\n'
                       '  format "raw"')
        return path

    def add_file_sink(self, name: str, slave: str | None = None) -> Path:
        """A playback PCM that writes what is played to a raw file (float32 as PortAudio writes it); over
        `slave` (a paced PCM) or over null (unpaced)."""
        path = self.root / f"{name}.out.f32"
        slave_pcm = f'"{slave}"' if slave else "{ type null }"
        self.add(name, f'  type file\n  slave.pcm {slave_pcm}\n  file "{path}"\n  format "raw"')
        return path

    def refresh(self) -> None:
        """Make PortAudio re-read the ALSA config (it enumerates devices once, at initialisation)."""
        assert portaudio.refresh_devices(portaudio.portaudio()), "a PortAudio stream is still open"


class PulseServer:
    """A private PulseAudio daemon: modules given as (name, args); `kill()` pulls the plug, `start()` puts
    it back."""

    def __init__(self, root: Path, modules: list[str]) -> None:
        self.root = root
        self.socket = root / "native"
        self.modules = modules
        self.proc: subprocess.Popen | None = None
        self.log = root / "pulse.log"
        self.holders: list[subprocess.Popen] = []
        self.held: list[str] = []  # sources whose latency is held low, again after each start()

    @property
    def server(self) -> str:
        return f"unix:{self.socket}"

    def start(self) -> None:
        if self.socket.exists():
            self.socket.unlink()
        env = {**os.environ, "HOME": str(self.root), "XDG_RUNTIME_DIR": str(self.root),
               "PULSE_RUNTIME_PATH": str(self.root / "rt"), "PULSE_STATE_PATH": str(self.root / "st")}
        args = [PULSE_BIN, "-n", "--daemonize=no", "--exit-idle-time=-1", "--use-pid-file=false",
                "--log-target=stderr", "--log-level=error", "--realtime=no", "--high-priority=no",
                "-L", f"module-native-protocol-unix socket={self.socket} auth-anonymous=1"]
        for module in self.modules:
            args += ["-L", module]
        with open(self.log, "ab") as log:
            self.proc = subprocess.Popen(args, env=env, stdout=log, stderr=log, start_new_session=True)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"pulseaudio exited: {self.log.read_text()[-2000:]}")
            try:
                with socket.socket(socket.AF_UNIX) as s:
                    s.connect(str(self.socket))
                break
            except OSError:
                time.sleep(0.05)
        else:
            raise RuntimeError("pulseaudio did not open its socket within 10 s")
        for source in self.held:
            self._hold(source)

    def hold_latency(self, source: str) -> None:
        """Keep a 10 ms recording client on `source` (for as long as the server runs). A null sink renders in
        blocks as long as its clients' lowest requested latency, 2 s without any: a fresh capture stream
        would then wait up to 2 s for its first block, which a USB card delivers within milliseconds."""
        self.held.append(source)
        self._hold(source)

    def _hold(self, source: str) -> None:
        """Start the client and return once its first samples arrived: the old long block is then over."""
        env = {**os.environ, "PULSE_SERVER": self.server, "HOME": str(self.root), "XDG_RUNTIME_DIR": str(self.root)}
        out = self.root / f"holder{len(self.holders)}.raw"  # a few hundred kB/s, deleted with tmp_path
        with open(out, "wb") as sink:
            self.holders.append(subprocess.Popen(["parec", "--raw", "--latency-msec=10", f"--device={source}"],
                                                 env=env, stdout=sink, stderr=subprocess.DEVNULL))
        deadline = time.monotonic() + 5.0
        while out.stat().st_size == 0:
            if time.monotonic() > deadline:
                raise RuntimeError(f"parec on {source} received nothing within 5 s")
            time.sleep(0.02)

    def kill(self) -> None:
        self._stop_holders()
        if self.proc is not None and self.proc.poll() is None:
            os.kill(self.proc.pid, signal.SIGKILL)
            self.proc.wait(5)
        self.proc = None

    def _stop_holders(self) -> None:
        for proc in self.holders:
            proc.terminate()
            try:
                proc.wait(5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(5)
        self.holders.clear()

    def stop(self) -> None:
        self._stop_holders()
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.kill()
        self.proc = None

    def pcm(self, device: str) -> str:
        return f'  type pulse\n  server "{self.server}"\n  device "{device}"'


def tone_modules(sink: str, rate: int, frequency: float, channels: int = 2) -> list[str]:
    """A null sink with PulseAudio's sine generator playing into it (amplitude 0.5 FS on every channel):
    its monitor, `<sink>.monitor`, is a capture device paced at real time that carries a known tone.
    (PulseAudio's sine *source* is no good here: it hands out 2 s at once, then nothing for 2 s.)"""
    return [f"module-null-sink sink_name={sink} rate={rate} channels={channels}",
            f"module-sine sink={sink} frequency={frequency:g}"]
