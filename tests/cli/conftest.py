"""Helpers for the console-script tests: run a tool in-process or as the installed script."""

from __future__ import annotations

import os
import subprocess
import sys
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
