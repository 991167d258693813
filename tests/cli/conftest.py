"""Helpers for the console-script tests: run a tool in-process or as the installed script.

A console script started as a process pays the imports (torch, LeRobot: about 8 CPU seconds) every time; the
tests whose subject is the tool's work, not its process, call its main() here instead (`run_in_process`),
and every console script keeps at least one test that runs it as the installed script (`run_script`)."""

from __future__ import annotations

import contextlib
import io
import logging
import os
import signal
import subprocess
import sys
import warnings
from collections.abc import Callable
from pathlib import Path

import pytest

BIN = Path(sys.executable).parent


def run_main(main, argv: list[str]) -> int:
    """Run a tool's main() in this process; returns its exit status."""
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    return exit_.value.code


def run_script(name: str, *args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """Run an installed console script (the package's [project.scripts] entry) as a real subprocess."""
    script = BIN / name
    assert script.exists(), f"{script} missing: pip install -e . to install the console scripts"
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    return subprocess.run([str(script), *args], capture_output=True, text=True, timeout=120, cwd=cwd, env=env)


def _exit_code(code: object) -> int:
    """What a process exits with for SystemExit(code): None is 0, a message is 1 (printed to stderr)."""
    if code is None:
        return 0
    if isinstance(code, int):
        return code
    print(code, file=sys.stderr)
    return 1


SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT)


def run_in_process(main: Callable, *args: str, argv0: str | None = None) -> subprocess.CompletedProcess:
    """Run a console script's entry point in this process, with what its process would print: exit status,
    stdout, and on stderr its prints, the log records of WARNING and above (Python's last-resort handler in
    a process that configures no logging) and the warnings Python shows by default. The process-wide state
    a script sets (sys.argv, the root logger's handlers and level, signal handlers) is restored after it.

    `argv0`: the entry point reads sys.argv (LeRobot's scripts: `main()`); without it, `main(list(args))`
    (this package's tools). An exception that escapes is re-raised (a process would print its traceback)."""
    out, err = io.StringIO(), io.StringIO()
    handler = logging.StreamHandler(err)
    handler.setLevel(logging.WARNING)
    handler.setFormatter(logging.Formatter("%(message)s"))
    root = logging.getLogger()
    saved_argv, saved_handlers, saved_level = sys.argv, list(root.handlers), root.level
    signals = {s: signal.getsignal(s) for s in SIGNALS}  # lerobot-rollout installs its own shutdown handlers
    root.addHandler(handler)
    code = 0
    try:
        with warnings.catch_warnings(record=True) as shown, contextlib.redirect_stdout(out), \
                contextlib.redirect_stderr(err):
            warnings.resetwarnings()  # Python's default filters, not pytest's
            warnings.simplefilter("default")
            for category in (DeprecationWarning, PendingDeprecationWarning, ImportWarning, ResourceWarning):
                warnings.simplefilter("ignore", category)
            try:
                if argv0 is None:
                    main(list(args))
                else:
                    sys.argv = [argv0, *args]
                    main()
            except SystemExit as exc:
                code = _exit_code(exc.code)
            for w in shown:
                err.write(warnings.formatwarning(w.message, w.category, w.filename, w.lineno, w.line))
    finally:
        sys.argv = saved_argv
        root.handlers[:] = saved_handlers  # LeRobot's init_logging clears them and adds its own
        root.setLevel(saved_level)
        for number, previous in signals.items():
            if previous is not None:  # None: not set from Python, nothing to restore
                signal.signal(number, previous)
    return subprocess.CompletedProcess([argv0 or getattr(main, "__module__", "main"), *args], code,
                                       out.getvalue(), err.getvalue())
