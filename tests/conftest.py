"""Hermetic test environment: no hub access, HF caches in a temporary folder. And the one trained policy
of the session (`recipe`): examples/cpu_recipe.sh shortened, which the learning guard checks and the
saliency tests analyse, so that the suite trains it once."""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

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


RECIPE = Path(__file__).parents[1] / "examples" / "cpu_recipe.sh"
TINY_ACT = ("--policy.dim_model=64 --policy.dim_feedforward=128 --policy.n_encoder_layers=1 "
            "--policy.n_decoder_layers=1 --policy.n_vae_encoder_layers=1 --policy.chunk_size=10 "
            "--policy.n_action_steps=10 --policy.optimizer_lr=1e-3 --policy.optimizer_lr_backbone=1e-3 --log_freq=10 "
            # the recipe trains without the VAE; the guard keeps it, so its loss (L1 + KL) halves in 150 steps
            "--policy.use_vae=true")


@dataclass(frozen=True)
class Recipe:
    """A finished run of examples/cpu_recipe.sh: 4 demonstrations of 4 s (tactile 64 x 224, n_fft 512; top
    camera 48 x 64), a tiny ACT trained 150 steps, 3 held-out eval episodes tactile and 3 blanked, the report."""

    work: Path
    log: str  # its stdout and stderr

    @property
    def dataset(self) -> Path:
        return self.work / "dataset"

    @property
    def policy(self) -> Path:
        return self.work / "train" / "checkpoints" / "last" / "pretrained_model"

    camera = "{height: 64, n_fft: 512}"  # the recipe's tactile settings (datasets do not store them)


@pytest.hookimpl(tryfirst=True)  # before `-m` selects
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if "recipe" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.slow)  # it needs the session's training


@pytest.fixture(scope="session")
def recipe(tmp_path_factory: pytest.TempPathFactory) -> Recipe:
    work = tmp_path_factory.mktemp("cpu_recipe")
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}",
           "HF_HUB_OFFLINE": "1", "HF_HOME": str(work / "hf"), "EPISODES": "4", "EPISODE_S": "4",
           "STEPS": "150", "SAVE_FREQ": "150", "EVAL_EPISODES": "3", "EPISODE_LENGTH": "30", "WORKERS": "0",
           "TRAIN_ARGS": TINY_ACT}
    out = subprocess.run(["bash", str(RECIPE), str(work)], env=env, capture_output=True, text=True, timeout=840)
    assert out.returncode == 0, f"cpu_recipe.sh failed:\n{out.stdout[-3000:]}\n{out.stderr[-6000:]}"
    return Recipe(work, out.stdout + out.stderr)
