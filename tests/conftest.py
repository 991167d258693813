"""Hermetic test environment: no hub access, HF caches in a temporary folder."""

from __future__ import annotations

import os
import tempfile

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("HF_HOME", tempfile.mkdtemp(prefix="spectrobot-hf-"))

import pytest  # noqa: E402

from spectrobot_lerobot.sources.base import open_sources  # noqa: E402


@pytest.fixture(autouse=True)
def no_leaked_sources():
    """Every test closes what it opened: no device connection outlives its test."""
    before = open_sources()
    yield
    assert open_sources() == before, "a test left a source connection open"
