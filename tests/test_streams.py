"""tests/streams.py, the second pytest process of a session, on a project of its own: which tests run where,
that the second process's failures fail the session and its report is printed, and that an interrupted session
leaves no second process behind."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from streams import ROLE

TESTS = Path(__file__).parent

CONFTEST = f"""
import sys
sys.path.insert(0, {str(TESTS)!r})
pytest_plugins = ["streams"]

def pytest_configure(config):
    import streams
    streams.WAITING[:] = ["waiting/"]
"""

WAITING = """
import os, pathlib, time

def test_pass():
    pathlib.Path("pids", "waiting").write_text(str(os.getpid()))

def test_fail():
    assert os.environ.get("WAITING_FAILS") != "1"

def test_sleeps():
    if os.environ.get("INTERRUPT") == "1" or os.environ.get("HOLD") == "1":
        pathlib.Path("pids", "sleeping").write_text(str(os.getpid()))
        time.sleep(30)
        pathlib.Path("pids", "woke").write_text("")  # a second process left to run to its end
"""

OTHER = """
import os, pathlib, time

def test_other():
    pathlib.Path("pids", "other").write_text(str(os.getpid()))
    if os.environ.get("INTERRUPT") == "1":
        while not pathlib.Path("pids", "sleeping").exists():
            time.sleep(0.05)
        raise KeyboardInterrupt
    if os.environ.get("HOLD") == "1":
        time.sleep(30)
"""


@pytest.fixture
def project(tmp_path: Path) -> Path:
    (tmp_path / "conftest.py").write_text(CONFTEST)
    (tmp_path / "pytest.ini").write_text("[pytest]\n")
    for folder, text in (("waiting", WAITING), ("other", OTHER)):
        (tmp_path / folder).mkdir()
        (tmp_path / folder / f"test_{folder}.py").write_text(text)
    (tmp_path / "pids").mkdir()
    return tmp_path


def outer_env(**env: str) -> dict[str, str]:
    """This environment without the streams' own variables (this test may run in either process), plus `env`."""
    return {k: v for k, v in os.environ.items() if k not in (ROLE, "SPECTROBOT_TEST_STREAMS")} | env


def pytest_in(project: Path, *args: str, **env: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "-q", *args], cwd=project,
                          env=outer_env(**env), capture_output=True, text=True, timeout=120)


def pid(project: Path, name: str) -> int:
    return int((project / "pids" / name).read_text())


def test_the_waiting_tests_run_in_a_second_process_whose_failure_fails_the_session(project: Path):
    done = pytest_in(project, WAITING_FAILS="1")
    assert done.returncode == 1, done.stdout
    assert pid(project, "waiting") != pid(project, "other")  # two processes
    assert "the second pytest process" in done.stdout and "3 tests that wait in real time (waiting/)" in done.stdout
    assert "FAILED waiting/test_waiting.py::test_fail" in done.stdout
    lines = done.stdout.strip().splitlines()
    assert lines[-2].startswith("1 passed") and lines[-1].startswith(
        "spectrobot: and the second pytest process FAILED (exit 1): 1 failed, 2 passed"), lines[-3:]


def test_both_processes_select_with_the_same_command_line(project: Path):
    done = pytest_in(project, "-k", "pass or other", "--junitxml=report.xml")
    assert done.returncode == 0, done.stdout
    # each process its own JUnit file: the second's would be overwritten by the first's
    assert 'name="test_other"' in (project / "report.xml").read_text()
    assert 'name="test_pass"' in (project / "report.second.xml").read_text()
    assert "1 tests that wait in real time" in done.stdout
    assert done.stdout.strip().splitlines()[-1].startswith(
        "spectrobot: and the second pytest process passed (exit 0): 1 passed, 2 deselected")


@pytest.mark.parametrize(("args", "env"), [((), {"SPECTROBOT_TEST_STREAMS": "1"}), (("waiting",), {})],
                         ids=["turned off", "only waiting tests selected"])
def test_one_process_when_turned_off_or_nothing_else_runs(project: Path, args: tuple[str, ...], env: dict):
    done = pytest_in(project, *args, **env)
    assert done.returncode == 0, done.stdout
    assert "second pytest process" not in done.stdout
    if not args:
        assert pid(project, "waiting") == pid(project, "other")


def gone_within_a_second(pid: int) -> bool:
    """Ended: no such process, or a zombie (an orphan's is reaped by init, whenever init gets to it)."""
    deadline = time.monotonic() + 1.0
    while time.monotonic() < deadline:
        try:
            if Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z":
                return True
        except FileNotFoundError:
            return True
        time.sleep(0.05)
    return False


def test_a_session_killed_outright_takes_the_second_process_with_it(project: Path):
    first = subprocess.Popen([sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "-q"], cwd=project,
                             env=outer_env(HOLD="1"), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        sleeping = project / "pids" / "sleeping"
        deadline = time.monotonic() + 60
        while not sleeping.exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        first.kill()
    finally:
        first.wait()
    second = pid(project, "sleeping")
    if not gone_within_a_second(second):
        os.kill(second, 9)
        pytest.fail(f"the second pytest process (pid {second}) outlived its killed session")


def test_an_interrupted_session_kills_the_second_process(project: Path):
    done = pytest_in(project, INTERRUPT="1")
    assert done.returncode == pytest.ExitCode.INTERRUPTED, done.stdout
    sleeping = pid(project, "sleeping")
    assert not (project / "pids" / "woke").exists()  # killed, not waited for
    if not gone_within_a_second(sleeping):
        os.kill(sleeping, 9)
        pytest.fail(f"the second pytest process (pid {sleeping}) outlived its interrupted session")
