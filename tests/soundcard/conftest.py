"""Real ALSA capture and playback devices for the sound-card tests, defined in a test-local ALSA config.

HOME points at a temporary folder whose `.asoundrc` defines the PCMs, so that ALSA, PortAudio and
sounddevice see them exactly as they see a sound card:

- `file` PCMs: ALSA's file plugin over `null` with an `infile`: delivers a known file's samples exactly
  (raw float32, the format PortAudio asks for), unpaced (far faster than real time);
- `pulse` PCMs: a private PulseAudio server (started and stopped by the test, on a socket in the temp
  folder) reached through ALSA's pulse plugin: sine sources paced at real time, a null sink, and its
  monitor (what was played), so a test can play into a real, paced device and read back what it got.
"""

from __future__ import annotations

import shutil
from collections.abc import Iterator
from pathlib import Path

import pytest
from sound_fakes import PULSE_BIN, PULSE_PLUGIN, AlsaHome, PulseServer
from system_parts import PORTAUDIO, PULSEAUDIO, missing

from spectrobot_lerobot.errors import SourceSdkMissingError
from spectrobot_lerobot.sources import portaudio, soundcard  # noqa: F401  (registers the source type; no sounddevice yet)


@pytest.fixture
def alsa(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[AlsaHome]:
    try:
        sd = portaudio.portaudio()
    except SourceSdkMissingError as exc:
        missing(f"PortAudio and sounddevice for the sound-card tests ({exc})", PORTAUDIO)
    home = tmp_path / "home"
    (home / ".config" / "pulse").mkdir(parents=True)
    (home / ".config" / "pulse" / "client.conf").write_text("autospawn = no\n")
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(home))  # else each client's runtime dir is a /tmp/pulse-* left behind
    monkeypatch.setenv("PULSE_CLIENTCONFIG", str(home / ".config" / "pulse" / "client.conf"))
    yield AlsaHome(home)
    monkeypatch.undo()
    portaudio.refresh_devices(sd)  # forget the test's devices


@pytest.fixture
def pulse_factory(tmp_path: Path) -> Iterator:
    if PULSE_BIN is None or shutil.which("parec") is None or not PULSE_PLUGIN.exists():
        missing("pulseaudio, parec and ALSA's pulse plugin for the paced sound-card tests", PULSEAUDIO)
    servers: list[PulseServer] = []

    def make(*modules: str | list[str]) -> PulseServer:
        root = tmp_path / f"pulse{len(servers)}"
        root.mkdir()
        server = PulseServer(root, [m for group in modules for m in ([group] if isinstance(group, str) else group)])
        servers.append(server)
        server.start()
        return server

    yield make
    for server in servers:
        server.stop()

