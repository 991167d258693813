"""`server.py` as a child process, for the openDAQ tests, the fault matrix and the soak benchmark."""

from __future__ import annotations

import contextlib
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

SERVER_SCRIPT = Path(__file__).with_name("server.py")
HOST = "daq.nd://127.0.0.1"
READY_TIMEOUT_S = 20.0


class OpenDAQServer:
    """`tests/opendaq/server.py` as a child process; `command()` steers its Python signal."""

    def __init__(self, port: int, *args: str) -> None:
        self.port = port
        self.connection = f"{HOST}:{port}"
        self.args = ["--port", str(port), *args]
        self.process: subprocess.Popen[str] | None = None
        self._pump_thread = threading.Thread()
        self.replies: queue.Queue[str] = queue.Queue()

    def start(self) -> OpenDAQServer:
        self.process = subprocess.Popen(
            [sys.executable, str(SERVER_SCRIPT), *self.args], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL, text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})
        self.replies = queue.Queue()
        self._pump_thread = threading.Thread(target=self._pump, args=(self.process, self.replies), daemon=True)
        self._pump_thread.start()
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
        self._close_pipes()

    def _close_pipes(self) -> None:
        """Our ends of its pipes, once it exited (the pump ends at EOF), so no fd outlives the process."""
        if self.process is None:
            return
        self._pump_thread.join(5)
        for pipe in (self.process.stdin, self.process.stdout):
            if pipe is not None:
                with contextlib.suppress(OSError):  # stdin: a write may be pending to a dead reader
                    pipe.close()

    def freeze(self) -> None:
        """SIGSTOP: the process and its sockets stay, nothing moves (a hung device)."""
        assert self.process is not None
        self.process.send_signal(signal.SIGSTOP)

    def thaw(self) -> None:
        assert self.process is not None
        self.process.send_signal(signal.SIGCONT)

    def stop(self) -> None:
        if self.process is None:
            return
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGCONT)  # a frozen server cannot act on SIGTERM
            self.process.terminate()
            try:
                self.process.wait(5)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(5)
        self._close_pipes()
        self.process = None
