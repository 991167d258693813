"""A pytest plugin (tests/conftest.py loads it): one session, two pytest processes. The tests that mostly wait in
real time (openDAQ servers, sound servers, pseudo-terminals, paced loops: WAITING) go to a second pytest
process, started when the collection ends, so that their waits overlap the other tests instead of adding to
them. Both processes parse the same command line and select the same tests; each keeps its part. The second
one's report is printed at the end of the first one's, its failures fail the session, and an interrupted or
killed session takes it along; with --junitxml=F it writes F's stem + .second.xml. SPECTROBOT_TEST_STREAMS=1
keeps everything in one process.

What is in WAITING is also what must not run twice at once: every test that starts an openDAQ server (fixed
ports; mDNS answers inside the namespace), and every sound-card test."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

#: node id prefixes (relative to the rootdir) of the tests that run in the second process: those that wait for
#: servers, sound, pseudo-terminals and paced loops, then (stop 35: the first process was the session's longest
#: stream, the second ended ~220 s before it) the live simulated robot, the Teensy source, the camera faults,
#: spectrobot-view's X server and the discovery runs, which mostly wait too (~100 s of the first's 504 s)
WAITING = ["tests/opendaq/", "tests/faults/test_faults_opendaq.py", "tests/soundcard/",
           "tests/faults/test_faults_listen.py", "tests/faults/test_faults_teensy.py",
           "tests/sim/test_robot_lerobot07.py", "tests/test_camera.py", "tests/sim/test_env.py",
           "tests/sim/test_robot.py", "tests/teensy/test_teensy_source.py", "tests/faults/test_faults_camera.py",
           "tests/cli/test_view.py", "tests/test_discovery.py"]
ROLE = "SPECTROBOT_TEST_STREAM"  # "waiting" in the second process
PARENT = "SPECTROBOT_TEST_STREAM_PARENT"  # the first process's pid, in the second
TIMEOUT_S = 1200  # the second process's tests have their own timeouts; this only bounds a hung interpreter


def waits(item: pytest.Item) -> bool:
    return item.nodeid.split("::")[0].startswith(tuple(WAITING))


@dataclass
class Second:
    """The second pytest process: how many tests it runs, its output file and when it ran."""

    process: subprocess.Popen[bytes]
    log: Path
    tests: int
    start: float
    end: float | None = None
    returncode: int | None = None
    summary: str = ""  # its last line ("N passed, M failed in T s")

    def __post_init__(self) -> None:
        # named as the lane's threads, which the leak checks leave out (tests/faults/leftovers.py)
        threading.Thread(target=self._watch, name="pytest-lane-second", daemon=True).start()

    def _watch(self) -> None:
        self.process.wait()
        self.end = time.monotonic()  # when it ended, for the summary

    def finish(self) -> None:
        """Wait for it (at most TIMEOUT_S); a process still running then is killed with its children."""
        try:
            self.returncode = self.process.wait(TIMEOUT_S)
        except subprocess.TimeoutExpired:
            self.stop()
            self.returncode = self.process.wait()
        self.end = self.end or time.monotonic()

    def stop(self) -> None:
        if self.process.poll() is None:
            os.killpg(self.process.pid, signal.SIGKILL)

    def failed(self) -> bool:
        return self.returncode not in (pytest.ExitCode.OK, pytest.ExitCode.NO_TESTS_COLLECTED)


_SECOND: list[Second] = []


def pytest_configure(config: pytest.Config) -> None:
    """The second process dies with the first (a session killed outright leaves no orphan behind): Linux's
    PR_SET_PDEATHSIG, and a first process already gone ends it at once."""
    if os.environ.get(ROLE) != "waiting" or PARENT not in os.environ:
        return
    import ctypes

    ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    if os.getppid() != int(os.environ[PARENT]):
        os._exit(1)


def pytest_ignore_collect(collection_path: Path, config: pytest.Config) -> bool | None:
    """The second process does not import the test modules it would not run (~5 CPU-s of imports)."""
    if os.environ.get(ROLE) != "waiting" or not collection_path.is_file():
        return None
    try:
        path = collection_path.relative_to(config.rootpath).as_posix()
    except ValueError:
        return None
    return None if path.startswith(tuple(WAITING)) else True


# after -k and -m selected (pytest_collection_modifyitems), and before tests/conftest.py's lane (trylast) orders
# what this process keeps
def pytest_collection_finish(session: pytest.Session) -> None:
    """Keep this process's part of the selected tests; in the first process, start the second on the rest
    (unless there is no rest, or nothing else)."""
    items = session.items
    if os.environ.get(ROLE) == "waiting":
        items[:] = [item for item in items if waits(item)]
        return
    waiting = sum(waits(item) for item in items)
    config = session.config
    if (os.environ.get("SPECTROBOT_TEST_STREAMS") == "1" or config.option.collectonly or waiting == 0
            or waiting == len(items)):
        return
    items[:] = [item for item in items if not waits(item)]
    fd, name = tempfile.mkstemp(prefix="spectrobot-second-stream-", suffix=".log")
    env = {**os.environ, ROLE: "waiting", PARENT: str(os.getpid()), "COLUMNS": str(shutil.get_terminal_size().columns)}
    args = list(config.invocation_params.args)
    if getattr(config.option, "xmlpath", None):  # a JUnit file of its own beside this one's (the last option wins)
        args.append(f"--junitxml={Path(config.option.xmlpath).with_suffix('.second.xml')}")
    process = subprocess.Popen([sys.executable, "-m", "pytest", *args],
                               cwd=config.invocation_params.dir, env=env, stdin=subprocess.DEVNULL, stdout=fd,
                               stderr=subprocess.STDOUT, start_new_session=True)  # its own autogroup: a fair share
    os.close(fd)
    _SECOND.append(Second(process, Path(name), waiting, time.monotonic()))


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    """The second process's end (killed if this session was interrupted): its failures are this session's."""
    for second in _SECOND:
        if exitstatus == pytest.ExitCode.INTERRUPTED:
            second.stop()
        second.finish()
        if second.failed() and session.exitstatus == pytest.ExitCode.OK:
            session.exitstatus = pytest.ExitCode.TESTS_FAILED


def pytest_terminal_summary(terminalreporter) -> None:
    """The second process's whole output, under a header that says what it ran and when."""
    for second in _SECOND:
        took = f"{second.end - second.start:.1f} s from the collection's end" if second.end else "did not end"
        terminalreporter.write_sep("=", f"the second pytest process ({took}): {second.tests} tests that wait in "
                                        f"real time ({', '.join(WAITING)})")
        text = second.log.read_text(errors="replace")
        terminalreporter.write(text if text.endswith("\n") else text + "\n")
        second.log.unlink(missing_ok=True)
        second.summary = next((line.strip("= ") for line in reversed(text.splitlines()) if line.strip()), "")


def pytest_unconfigure(config: pytest.Config) -> None:
    """After this process's own count, the second's: the session's last lines add up."""
    reporter = config.pluginmanager.get_plugin("terminalreporter")
    for second in _SECOND:
        if second.returncode is not None and reporter is not None:
            verdict = "FAILED" if second.failed() else "passed"
            reporter.write_line(f"spectrobot: and the second pytest process {verdict} (exit {second.returncode}): "
                                f"{second.summary or 'no output'}")
