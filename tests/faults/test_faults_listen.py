"""The fault matrix, audio output rows: `spectrobot-listen` (and a camera's `listen`) when the output refuses the
stream, is unplugged at the start, or is lost while playing. PortAudio's output is replaced by a fake
sounddevice module that fails as PortAudio does (PortAudioError from OutputStream, start or write)."""

from __future__ import annotations

import threading
import time
from types import SimpleNamespace

import numpy as np
import pytest

from spectrobot_lerobot import listen
from spectrobot_lerobot.cli import listen as listen_tool


class PortAudioError(Exception):
    """sounddevice.PortAudioError's stand-in."""


class FakeStream:
    def __init__(self, sd: FakeSd) -> None:
        self.sd, self.closed = sd, False

    def start(self) -> None:
        if self.sd.unplugged:
            raise PortAudioError("Error starting stream: Device unavailable [PaErrorCode -9985]")

    def write(self, data: np.ndarray) -> bool:
        if self.sd.unplugged:
            raise PortAudioError("Error writing stream: Unanticipated host error [PaErrorCode -9999]")
        self.sd.written += len(data)
        time.sleep(len(data) / 48_000)  # paced, as a device plays
        return False

    def close(self, ignore_errors: bool = True) -> None:
        self.closed = True


class FakeSd:
    """The part of sounddevice the listener uses: one output device accepting 48 kS/s only."""

    PortAudioError = PortAudioError

    def __init__(self) -> None:
        self.unplugged = False
        self.written = 0
        self.default = SimpleNamespace(device=(0, 1))

    def query_devices(self) -> list[dict]:
        return [{"index": 1, "name": "fake headphones", "max_output_channels": 2, "max_input_channels": 0,
                 "default_samplerate": 48_000.0}]

    def check_output_settings(self, device, channels, dtype, samplerate) -> None:
        if self.unplugged or samplerate != 48_000:
            raise PortAudioError("Invalid sample rate [PaErrorCode -9997]")

    def OutputStream(self, device, samplerate, channels, dtype, latency) -> FakeStream:  # noqa: N802
        if self.unplugged:
            raise PortAudioError("Error opening OutputStream: Device unavailable [PaErrorCode -9985]")
        if samplerate != 48_000:
            raise PortAudioError("Error opening OutputStream: Invalid sample rate [PaErrorCode -9997]")
        return FakeStream(self)


@pytest.fixture
def sd(monkeypatch) -> FakeSd:
    fake = FakeSd()
    monkeypatch.setattr(listen, "portaudio", lambda: fake)
    return fake


ROWS = [  # (attack, arguments, set-up, exit status, words of the one error line)
    ("the output refuses the rate", ["--output_rate=44100"], lambda sd: None, 1,
     ["output='fake'", "refuses output_rate=44100", "Invalid sample rate", "it accepts 48000 S/s"]),
    ("the output is unplugged at the start", [], lambda sd: setattr(sd, "unplugged", True), 1,
     ["output='fake'", "Device unavailable", "accepts none of the standard rates"]),
]


@pytest.mark.parametrize(("attack", "args", "setup", "code", "words"), ROWS, ids=[r[0] for r in ROWS])
def test_an_output_fault_is_one_error_line(sd, capsys, attack, args, setup, code, words):
    setup(sd)
    with pytest.raises(SystemExit) as exit_:
        listen_tool.main(["--output=fake", "--seconds=1", *args])
    err = capsys.readouterr().err
    assert exit_.value.code == code, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("spectrobot-listen: error: "), err
    for w in words:
        assert w in lines[0], lines[0]
    assert not [t for t in threading.enumerate() if t.name == "spectrobot-listen"]


def test_an_output_lost_while_playing_is_said_and_played_again_when_it_answers(sd, caplog):
    listener = listen_tool.ListenConfig(output="fake").listener()
    listener.start()
    try:
        time.sleep(0.8)
        before = sd.written
        assert before > 0
        sd.unplugged = True
        time.sleep(1.0)
        assert listener.output_losses == 1 and listener.error is None
        lost_at = sd.written
        sd.unplugged = False
        time.sleep(2.5)  # retried every OUTPUT_RETRY_S
    finally:
        listener.stop()
    assert sd.written > lost_at + 0.5 * 48_000  # it plays again
    assert listener.output_losses == 1 and listener.error is None
    messages = [r.getMessage() for r in caplog.records]
    assert sum("the audio output failed" in m for m in messages) == 1
    assert sum("answers again; playing" in m for m in messages) == 1
