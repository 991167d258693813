"""Fixtures for the openDAQ tests: a real openDAQ server process, started and stopped by each fixture.

Every process here that creates an openDAQ Instance (this pytest process and the servers it starts)
must run in a private network namespace, see netns.py; `private_netns` refuses to go on otherwise.
"""

from __future__ import annotations

import os
import queue
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from opendaq_netns import WRAPPER, in_private_netns

pytest.importorskip("opendaq")

SERVER_SCRIPT = Path(__file__).with_name("server.py")
CONNECTION = "daq.nd://127.0.0.1"
READY_TIMEOUT_S = 20.0


@pytest.fixture(scope="session")
def private_netns() -> None:
    if not in_private_netns():
        pytest.fail("openDAQ tests create openDAQ Instances, whose mDNS discovery must not leave this machine: "
                    f"run pytest inside a private network namespace:\n  {WRAPPER}", pytrace=False)


class OpenDAQServer:
    """`tests/opendaq/server.py` as a child process; `command()` steers its Python signal."""

    def __init__(self, port: int, *args: str) -> None:
        self.port = port
        self.connection = f"{CONNECTION}:{port}"
        self.args = ["--port", str(port), *args]
        self.process: subprocess.Popen[str] | None = None
        self.replies: queue.Queue[str] = queue.Queue()

    def start(self) -> OpenDAQServer:
        self.process = subprocess.Popen(
            [sys.executable, str(SERVER_SCRIPT), *self.args], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL, text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})
        self.replies = queue.Queue()
        threading.Thread(target=self._pump, args=(self.process, self.replies), daemon=True).start()
        self._expect("READY", READY_TIMEOUT_S)
        return self

    @staticmethod
    def _pump(process: subprocess.Popen[str], replies: queue.Queue[str]) -> None:
        assert process.stdout is not None
        for line in process.stdout:
            replies.put(line.strip())

    def _expect(self, word: str, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                if self.replies.get(timeout=0.1).startswith(word):
                    return
            except queue.Empty:
                if self.process is not None and self.process.poll() is not None:
                    raise RuntimeError(f"openDAQ test server exited with {self.process.returncode}") from None
        raise TimeoutError(f"openDAQ test server did not answer {word!r} within {timeout} s")

    def command(self, line: str) -> None:
        assert self.process is not None and self.process.stdin is not None
        self.process.stdin.write(line + "\n")
        self.process.stdin.flush()
        self._expect("OK", 5.0)

    def kill(self) -> None:
        """Stop it the hard way (a crashed server, a pulled cable)."""
        if self.process is not None and self.process.poll() is None:
            self.process.kill()
            self.process.wait(5)

    def stop(self) -> None:
        if self.process is None:
            return
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(5)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(5)
        if self.process.stdin is not None:
            self.process.stdin.close()
        self.process = None


def _server(port: int, *args: str) -> Iterator[OpenDAQServer]:
    server = OpenDAQServer(port, *args).start()
    try:
        yield server
    finally:
        server.stop()


@pytest.fixture(scope="module")
def server_20k(private_netns: None) -> Iterator[OpenDAQServer]:
    """Reference device at 20 kS/s (sines of 2 kHz, amplitude 0.1) + PySine 3 kHz, amplitude 1."""
    yield from _server(7420, "--rate", "20000", "--frequency", "2000", "--amplitude", "0.1",
                       "--py-rate", "20000", "--py-frequency", "3000", "--py-amplitude", "1.0")


@pytest.fixture(scope="module")
def server_200k(private_netns: None) -> Iterator[OpenDAQServer]:
    """Reference device at 200 kS/s, sines of 9 kHz (its maximum is 10 kHz); PySine at 200 kS/s, 61 kHz."""
    yield from _server(7421, "--rate", "200000", "--frequency", "9000", "--amplitude", "1.0",
                       "--py-rate", "200000", "--py-frequency", "61000", "--py-amplitude", "1.0")


@pytest.fixture
def fresh_server(private_netns: None) -> Iterator[OpenDAQServer]:
    """A server of its own for tests that change it, kill it or restart it."""
    yield from _server(7422, "--rate", "20000", "--py-rate", "20000", "--py-frequency", "3000")
