"""The system parts the tests drive (openDAQ's wheel, a C compiler, the ARM compiler, Xvfb, PortAudio,
PulseAudio, the overlays of scripts/diffusers.sh and scripts/lerobot07.sh). A test whose part is missing is
skipped here, with its reason in the summary (`-rs`), and fails where `CI=true`: a CI run never passes by
skipping what it was meant to test.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import shutil
from collections.abc import Mapping
from types import ModuleType
from typing import NoReturn

import pytest


def in_ci() -> bool:
    return os.environ.get("CI", "").strip().lower() in ("true", "1", "yes")


def missing(what: str, install: str) -> NoReturn:
    """Skip (locally) or fail (CI=true) the current test: `what` is missing, `install` brings it."""
    message = f"{what} is missing; install: {install}"
    if in_ci():
        pytest.fail(f"CI=true and {message}", pytrace=False)
    pytest.skip(message)


def require_module(name: str, what: str, install: str) -> ModuleType:
    try:
        return importlib.import_module(name)
    except (ImportError, OSError) as exc:  # OSError: a wheel whose shared library cannot load
        missing(f"{what} ({type(exc).__name__}: {exc})", install)


def require_program(program: str, what: str, install: str) -> str:
    path = shutil.which(program)
    if path is None:
        missing(f"{what} ({program} is not on PATH)", install)
    return path


OPENDAQ = ("opendaq", "openDAQ's Python wheel", "pip install -e '.[dev]' (or pip install 'opendaq>=3.40')")
CC = "cc", "apt-get install --no-install-recommends gcc (or set CC)"
ARM_GCC = "arm-none-eabi-gcc", "apt-get install --no-install-recommends gcc-arm-none-eabi"
XVFB = "Xvfb", "apt-get install --no-install-recommends xvfb"
PORTAUDIO = "apt-get install --no-install-recommends libportaudio2, and pip install -e '.[dev]' (sounddevice)"
PULSEAUDIO = "apt-get install --no-install-recommends pulseaudio pulseaudio-utils libasound2-plugins"
DIFFUSERS = "run the tests through scripts/test.sh, which builds it (scripts/diffusers.sh says why it could not)"
LEROBOT07 = "run the tests through scripts/test.sh, which builds it (scripts/lerobot07.sh says why it could not)"


def with_overlay(env: Mapping[str, str], overlay: str) -> dict[str, str]:
    """`env` with a pip --target overlay (scripts/overlay.sh) first on PYTHONPATH."""
    return {**env, "PYTHONPATH": os.pathsep.join(p for p in (overlay, env.get("PYTHONPATH")) if p)}


def diffusers_env() -> dict[str, str]:
    """The environment of a process that can import diffusers (LeRobot's diffusion extra): the overlay of
    scripts/diffusers.sh first on PYTHONPATH, or this one where the venv has diffusers itself; skips the current
    test (fails it with CI=true) when neither does."""
    overlay = os.environ.get("SPECTROBOT_DIFFUSERS")
    if overlay is not None:
        return with_overlay(os.environ, overlay)
    if importlib.util.find_spec("diffusers") is None:
        missing("diffusers (SPECTROBOT_DIFFUSERS, the overlay scripts/diffusers.sh builds)", DIFFUSERS)
    return dict(os.environ)


def require_lerobot07() -> None:
    """Skip the current test (fail it with CI=true) when the session has no LeRobot 0.7 overlay."""
    if os.environ.get("SPECTROBOT_LEROBOT07") is None:
        missing("LeRobot 0.7 (SPECTROBOT_LEROBOT07, the overlay scripts/lerobot07.sh builds)", LEROBOT07)
