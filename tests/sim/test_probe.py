"""A reduced run of benchmarks/bench_tactile_probe.py: the simulated world reproduces the paper's ordering,
long windows hold the content when the bin is chosen, short windows do not, the top camera never does.
(Deterministic: seeded world, seeded folds; the full 40-per-class table is in docs/simulation.md.)"""

from __future__ import annotations

import pickle
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parents[2] / "benchmarks"))
import bench_tactile_probe as probe  # noqa: E402

from spectrobot_lerobot.sim.world import CLASSES  # noqa: E402

PER_CLASS = 6  # 5 folds need 5 per class; at 6 the long window scores 1.0, the short <= 0.29, the top 0.125
pytestmark = pytest.mark.slow  # 24 simulated episodes


def make_runs(work: Path) -> None:
    """The probed episodes, to work/runs.pkl: made by this file run as a script, a job of the session's lane
    (tests/conftest.py), on the core the other tests leave free."""
    names = ("20k_nfft512", "20k_nfft64")
    runs = [probe.run_episode((0, i, 20_000, names)) for i in range(4 * PER_CLASS)]
    (work / "runs.pkl").write_bytes(pickle.dumps(runs))


LANE_JOBS = {"probe_runs": lambda work: {"argv": [sys.executable, __file__, str(work)], "timeout": 300}}


@pytest.fixture(scope="module")
def runs(lane) -> list[dict]:
    job = lane["probe_runs"]
    job.output()  # it succeeded
    return pickle.loads((job.work / "runs.pkl").read_bytes())


def accuracy(runs: list[dict], name: str, offset: int) -> float:
    labels = np.array([CLASSES.index(r["content"]) for r in runs])
    images = np.stack([r["frames"][name][offset] for r in runs]).astype(np.float32)
    return probe.probe(probe.band_features(images, 10_000.0), labels)


@pytest.mark.timeout(300)
def test_the_long_window_tells_the_content_when_the_bin_is_chosen(runs):
    assert accuracy(runs, "20k_nfft512", 0) >= 0.85
    assert accuracy(runs, "20k_nfft512", -probe.COMMIT_FRAMES) >= 0.85


@pytest.mark.parametrize("offset", [-probe.COMMIT_FRAMES, -5, 0])
def test_the_short_window_no_longer_does(runs, offset):
    # up to the decision; after it the carry heads for its bin, and the motion may show that (the robot's own
    # action, as real motors would)
    assert accuracy(runs, "20k_nfft64", offset) <= 0.5


def test_the_top_camera_cannot_see_the_content(runs):
    labels = np.array([CLASSES.index(r["content"]) for r in runs])
    top = np.stack([r["top"][::4, ::4].reshape(-1) for r in runs]).astype(np.float32)
    assert probe.probe(top, labels) <= 0.5


if __name__ == "__main__":
    make_runs(Path(sys.argv[1]))
