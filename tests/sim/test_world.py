"""The simulated world: deterministic, the expert sorts every class, and only vibration tells them apart."""

from __future__ import annotations

import numpy as np
import pytest

from spectrobot_lerobot.sim.expert import Plan, expert_action
from spectrobot_lerobot.sim.vibration import CONTENTS, MODES_HZ, Rattle
from spectrobot_lerobot.sim.world import CLASSES, World

FS = 20_000.0


def run_episode(index: int, seed: int = 0) -> tuple[World, np.ndarray, list]:
    """One expert episode stepped at 30 fps; returns the world, its samples and the impacts."""
    world = World(seed, FS)
    ep = world.begin_episode(index)
    impacts: list = []
    step = ep.rattle.step

    def spy(*args):
        out = step(*args)
        impacts.extend(out)
        return out

    ep.rattle.step = spy
    chunks = []
    for _ in range(int(Plan.draw(seed, index).total * 30) + 15):
        world.set_targets(expert_action(ep, world.time, seed))
        chunks.append(world.step(1 / 30))
    return world, np.concatenate(chunks), impacts


@pytest.fixture(scope="module")
def episodes() -> dict[str, tuple[World, np.ndarray, list]]:
    out = {}
    for index in range(4):
        world, x, impacts = run_episode(index)
        out[world.episode.content] = (world, x, impacts)
    return out


def test_every_four_episodes_cover_the_four_classes():
    world = World(3)
    assert sorted(world.content_of(i) for i in range(4)) == sorted(CLASSES)
    assert sorted(world.content_of(i) for i in range(4, 8)) == sorted(CLASSES)


def test_the_expert_picks_shakes_and_delivers_every_class_to_its_bin(episodes):
    assert set(episodes) == set(CLASSES)
    for content, (world, _, _) in episodes.items():
        ep = world.episode
        assert ep.lifted and ep.released and ep.delivered == content and ep.success


def test_same_seed_same_samples_and_another_seed_differs():
    _, a, _ = run_episode(1, seed=5)
    _, b, _ = run_episode(1, seed=5)
    _, c, _ = run_episode(1, seed=6)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a[: len(c)], c[: len(a)])


def test_contents_set_the_impacts(episodes):
    counts = {c: len(episodes[c][2]) for c in CLASSES}
    assert counts["empty"] == 0
    assert counts["1_spacer"] > 20 and counts["7_spacers"] > 3 * counts["1_spacer"]
    peak = {c: max((i.amplitude for i in episodes[c][2]), default=0.0) for c in CLASSES}
    assert peak["7_nuts"] > 3 * peak["7_spacers"]


def test_one_impact_does_not_tell_one_spacer_from_seven(episodes):
    one = np.array([i.amplitude for i in episodes["1_spacer"][2]])
    seven = np.array([i.amplitude for i in episodes["7_spacers"][2]])
    # same objects: every single 1-spacer impact could have come from the 7-spacer box, and the strong
    # ones are as strong; what differs is how many and how often (temporal context)
    assert np.mean((one >= seven.min()) & (one <= seven.max())) > 0.95
    assert 0.5 < np.percentile(one, 90) / np.percentile(seven, 90) < 2.0


def test_metal_rings_higher_than_plastic(episodes):
    def high_mode_share(content: str) -> float:  # modes above 7 kHz vs the lowest mode, per impact
        gains = np.array([i.gains for i in episodes[content][2]])
        return float(np.median(gains[:, MODES_HZ > 7_000].sum(axis=1) / gains[:, 0]))

    assert high_mode_share("7_nuts") > 5 * high_mode_share("7_spacers")


def test_vision_cannot_see_the_content():
    a, b = World(0), World(0)
    a.begin_episode(0)
    b.begin_episode(0)
    b.episode.content = next(c for c in CLASSES if c != a.episode.content)
    b.episode.rattle = Rattle(b.episode.content, np.random.default_rng(0))
    np.testing.assert_array_equal(a.render_top(), b.render_top())


def test_a_box_at_rest_is_silent_of_impacts():
    rattle = Rattle("7_nuts", np.random.default_rng(0))
    assert CONTENTS["7_nuts"][1] == 7
    assert sum(len(rattle.step(0.0, k * 1e-3, 1e-3)) for k in range(2_000)) == 0
    assert sum(len(rattle.step(2.0, k * 1e-3, 1e-3)) for k in range(2_000)) == 0  # pushed up: stays down
