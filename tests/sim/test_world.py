"""The simulated world as an instrument: physics that follows the commanded motion (not the control rate),
an expert that is content-blind until its decision, and contents that only the vibration tells apart."""

from __future__ import annotations

import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from spectrobot_lerobot.sim.expert import (
    CARRY_PITCH,
    CARRY_Z,
    GRASP_PITCH,
    GRASP_Z,
    HOVER_Z,
    PHASE_NAMES,
    ROLL_DEG,
    SHAKE_CYCLES,
    SHAKE_HZ,
    SHAKE_M,
    SHAKE_RADIAL,
    SHAKE_RAMP_S,
    SHAKE_S,
    Plan,
    expert_action,
    expert_point,
)
from spectrobot_lerobot.sim.vibration import CONTENTS, MODE_Q, MODES_HZ, RING_S, Impact, Rattle, SensorSynth
from spectrobot_lerobot.sim.world import BIN_R, BOX_PAN_DEG, BOX_R, CLASSES, HOME_TIP, World, reach_fraction

FS = 20_000.0
G = 9.81


@dataclass
class Run:
    world: World
    plan: Plan
    fps: float
    times: list = field(default_factory=list)  # world time of every physics step
    accel: list = field(default_factory=list)  # the held box's vertical acceleration, m/s^2 (0 when not held)
    speeds: list = field(default_factory=list)  # |joint speed| per physics step, deg/s
    impacts: list = field(default_factory=list)
    samples: list = field(default_factory=list)
    actions: list = field(default_factory=list)  # per control step: (action, joints, top image)

    @property
    def episode(self):
        return self.world.episode

    def relative(self) -> np.ndarray:
        return np.array(self.times) - self.episode.start_time

    def durations(self) -> tuple[float, ...]:
        return self.plan.durations

    def phase_mask(self, name: str, margin: float = 0.0) -> np.ndarray:
        ends = np.cumsum(self.durations())
        i = PHASE_NAMES.index(name)
        start = ends[i - 1] if i else 0.0
        t = self.relative()
        return (t >= start - margin) & (t < ends[i] + margin)


def run_episode(index: int, seed: int = 0, fps: float = 30.0, content: str | None = None,
                record_steps: bool = False, extra_s: float = 0.3) -> Run:
    """One expert episode with the world stepped at the control rate `fps` (the env's way)."""
    world = World(seed, FS)
    ep = world.begin_episode(index)
    if content is not None:  # the same episode with other contents: only the rattle differs
        ep.content = content
        ep.rattle = Rattle(content, np.random.default_rng([seed, index, 23]))
    run = Run(world, Plan.draw(seed, index), fps)
    physics = world._physics

    def spy(dt: float) -> list:
        out = physics(dt)
        run.times.append(world.time)
        run.accel.append(world.box_accel if ep.held else 0.0)
        run.speeds.append(np.abs(world.qd).copy())
        run.impacts.extend(out)
        return out

    world._physics = spy
    for _ in range(int((sum(run.durations()) + extra_s) * fps)):
        action = expert_action(ep, world.time, seed)
        if record_steps:
            run.actions.append((action, world.joints(), world.render_top()))
        world.set_targets(action)
        run.samples.append(world.step(1.0 / fps))
    return run


def commanded_accel(run: Run) -> np.ndarray:
    """The vertical acceleration the commanded tip path implies, at every physics step."""
    t = np.array(run.times)
    z = np.array([expert_point(run.episode, tt, 0)[2] for tt in t])
    return np.gradient(np.gradient(z, t), t)


@pytest.fixture(scope="module")
def runs() -> dict[int, Run]:
    return {i: run_episode(i) for i in range(8)}


def strong(impacts: list, level: float = 0.01) -> int:
    return sum(1 for i in impacts if i.amplitude > level)


def test_every_four_episodes_cover_the_four_classes():
    world = World(3)
    assert sorted(world.content_of(i) for i in range(4)) == sorted(CLASSES)
    assert sorted(world.content_of(i) for i in range(4, 8)) == sorted(CLASSES)


def test_the_expert_picks_shakes_and_delivers_every_class_to_its_bin(runs):
    assert {r.episode.content for r in runs.values()} == set(CLASSES)
    for run in runs.values():
        ep = run.episode
        assert ep.lifted and ep.released and ep.delivered == ep.content and ep.success


def test_every_pose_of_the_expert_is_well_inside_the_arms_reach():
    # a stretched arm is singular: its joints would whip, and the box's motion would not be the commanded one
    worst = 0.0
    for r in np.linspace(*BOX_R, 5):
        for pan in np.radians(np.linspace(-BOX_PAN_DEG, BOX_PAN_DEG, 5)):
            x, y = r * math.cos(pan), r * math.sin(pan)
            for z, pitch in ((HOVER_Z, GRASP_PITCH), (GRASP_Z, GRASP_PITCH), (CARRY_Z + SHAKE_M[1], CARRY_PITCH),
                             (CARRY_Z - SHAKE_M[1], CARRY_PITCH)):
                worst = max(worst, reach_fraction(x, y, z, pitch))
            out = (r + SHAKE_RADIAL * SHAKE_M[1]) / r  # the shake's circle reaches out as far as this
            worst = max(worst, reach_fraction(x * out, y * out, CARRY_Z, CARRY_PITCH))
    worst = max(worst, reach_fraction(*HOME_TIP), reach_fraction(BIN_R, 0, CARRY_Z, CARRY_PITCH))
    assert worst < 0.95


def test_same_seed_same_samples_and_another_seed_differs():
    a = np.concatenate(run_episode(1, seed=5).samples)
    b = np.concatenate(run_episode(1, seed=5).samples)
    c = np.concatenate(run_episode(1, seed=6).samples)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a[: len(c)], c[: len(a)])


@pytest.mark.parametrize("fs", [2_000.0, 20_000.0, 200_000.0])  # no mode, 3 modes, all 7 below Nyquist
def test_impacts_ring_exactly_as_one_at_a_time_would_add_them(fs):
    """The synthesis adds all ringing impacts of a block at once; its samples are those of adding each
    impact's ring over [time, time + RING_S) in turn, at every rate and block split, to rounding: numpy's
    vectorised exp and sin can differ in the last bit with the arrays' shapes (measured: 1 sample in 1161 by
    5.6e-17 here), so not bit for bit. A ring left out or misplaced differs by > 1e-4 g."""
    rng = np.random.default_rng(7)
    impacts = [Impact(float(t), float(a), rng.uniform(0.3, 1.0, len(MODES_HZ)), rng.uniform(0, 2 * np.pi,
               len(MODES_HZ))) for t, a in zip(np.sort(rng.uniform(0.0, 0.05, 300)), rng.uniform(0.01, 0.1, 300),
                                                strict=True)]
    synth, still = SensorSynth(fs, seed=3, n_joints=6), np.zeros(6)
    plain = SensorSynth(fs, seed=3, n_joints=6)  # the same noise, no impacts
    t0, got, want = 0.0, [], []
    for n in (int(0.005 * fs), 1, int(0.013 * fs), int(0.04 * fs)):  # blocks of 5 ms, 1 sample, 13 ms, 40 ms
        t = t0 + np.arange(n) / fs
        new = [i for i in impacts if t0 <= i.time < t0 + n / fs]
        got.append(synth.render(n, t0, still, new))
        x = plain.render(n, t0, still, [])
        modes = 0.45 * fs > MODES_HZ
        for imp in impacts:
            lo, hi = np.searchsorted(t, [imp.time, imp.time + RING_S])
            if hi > lo and modes.any():
                tt = (t[lo:hi] - imp.time)[:, None]
                ring = imp.gains[modes] * np.exp(-tt / (MODE_Q / (np.pi * MODES_HZ[modes]))) * np.sin(
                    2 * np.pi * MODES_HZ[modes] * tt + imp.phases[modes])
                x[lo:hi] += imp.amplitude * np.sum(ring, axis=1)
        want.append(x)
        t0 += n / fs
    np.testing.assert_allclose(np.concatenate(got), np.concatenate(want), rtol=0, atol=1e-12)
    assert np.isfinite(np.concatenate(got)).all()


def test_the_shake_accelerates_the_box_as_its_amplitude_and_frequency_imply(runs):
    for run in runs.values():
        peak = np.abs(np.array(run.accel)[run.phase_mask("shake")]).max()
        kinematic = run.plan.shake_peak_accel  # amplitude x (2 pi f)^2
        assert 0.7 * kinematic <= peak <= 1.3 * kinematic, (run.episode.index, peak, kinematic)
        assert peak >= 1.5 * G  # the contents leave the floor on every cycle


def test_no_phase_has_an_acceleration_spike_beyond_twice_the_commanded_one(runs):
    for run in list(runs.values())[:4]:
        measured, commanded = np.abs(np.array(run.accel)), np.abs(commanded_accel(run))
        for name in PHASE_NAMES:
            phase = run.phase_mask(name)
            if not phase.any():
                continue
            allowed = 2 * commanded[run.phase_mask(name, margin=0.1)].max() + 0.5  # servo lag; 0.5 m/s^2 floor
            assert measured[phase].max() <= allowed, (run.episode.index, name)


def impact_counts(work: Path) -> None:
    """The strong impacts of 8 episodes at 30 and at 60 control steps a second, to work/counts.json: made by
    this file run as a script, a job of the session's lane (tests/conftest.py)."""
    counts: dict[str, list[int]] = {}
    for fps in (30, 60):
        for index in range(8):
            run = run_episode(index, fps=float(fps))
            counts.setdefault(f"{fps} {run.episode.content}", []).append(strong(run.impacts))
    (work / "counts.json").write_text(json.dumps(counts))


LANE_JOBS = {"control_rate_counts": lambda work: {"argv": [sys.executable, __file__, str(work)], "timeout": 300}}


def test_impacts_do_not_depend_on_the_control_rate(lane):
    job = lane["control_rate_counts"]
    job.output()  # it succeeded
    counts = json.loads((job.work / "counts.json").read_text())
    for content in CLASSES:
        a, b = np.mean(counts[f"30 {content}"]), np.mean(counts[f"60 {content}"])
        assert abs(a - b) <= 0.25 * max(a, b) + 3, (content, counts[f"30 {content}"], counts[f"60 {content}"])


def test_the_contents_settle_during_the_hold_and_the_carry_does_not_rattle(runs):
    for run in runs.values():
        hold_start = run.plan.start("hold")
        late = [i for i in run.impacts if i.time - run.episode.start_time > hold_start + 0.25]
        assert late == [], (run.episode.index, run.episode.content)
        carry = np.array(run.accel)[run.phase_mask("carry")]
        assert carry.min() > -0.5 * G  # nothing on the box floor is lifted off it


@pytest.fixture(scope="module")
def swapped() -> list[Run]:
    """One episode played with each of the four contents, every control step's action, joints and top image."""
    return [run_episode(5, content=c, record_steps=True) for c in CLASSES]


def test_the_expert_is_content_blind_until_the_decision(swapped):
    runs = swapped
    decision = math.ceil(runs[0].plan.decision * 30 - 1e-9)
    for run in runs[1:]:
        for (a, q, top), (a0, q0, top0) in zip(run.actions[:decision], runs[0].actions[:decision], strict=True):
            np.testing.assert_array_equal(a, a0)
            np.testing.assert_array_equal(q, q0)
            np.testing.assert_array_equal(top, top0)
        assert not np.array_equal(np.array([a for a, _, _ in run.actions[decision:]]),
                                  np.array([a for a, _, _ in runs[0].actions[decision:]]))  # then the bin differs


def test_the_carry_heads_for_its_bin_from_its_first_frame(swapped):
    # the decision is the robot's own action: from the carry's first control step on, the pan moves towards
    # the content's bin, and the four bins' carries differ at once
    runs = swapped
    decision = math.ceil(runs[0].plan.decision * 30 - 1e-9)
    start = np.array([a for a, _, _ in runs[0].actions])[decision - 1, 0]
    for run in runs:
        pans = np.array([a for a, _, _ in run.actions])[decision: decision + 45, 0]
        side = np.sign(run.plan.carry_pan_deg(run.episode.content, run.episode.origin))
        assert side * (pans[1] - start) > 0, run.episode.content  # towards its bin at the first step
        assert np.all(side * np.diff(pans) >= -1e-9), run.episode.content  # and never back
    firsts = {round(float(np.array([a for a, _, _ in r.actions])[decision + 5, 0]), 6) for r in runs}
    assert len(firsts) == len(CLASSES)


def test_from_the_lift_on_the_timeline_is_the_same_for_every_episode():
    # what the arm does next follows from where it is in the lift: only the durations before it vary
    plans = [Plan.draw(0, i) for i in range(20)]
    tails = {tuple(round(d, 12) for d in p.durations[PHASE_NAMES.index("lift"):]) for p in plans}
    assert len(tails) == 1
    assert len({round(p.start("lift"), 9) for p in plans}) == 20  # the reach, descent and grasp vary
    assert len({round(p.shake_m, 9) for p in plans}) == 20  # and the shake's amplitude
    assert {p.shake_hz for p in plans} == {SHAKE_HZ}
    assert pytest.approx(SHAKE_CYCLES) == SHAKE_S * SHAKE_HZ


def test_the_shake_starts_as_the_lift_ends_and_stops_after_its_cycles(runs):
    run = runs[0]
    t = np.array(run.times) - run.episode.start_time
    z = np.array([expert_point(run.episode, tt, 0)[2] for tt in run.times])
    lift_end, shake_end = run.plan.end("lift"), run.plan.end("shake")
    shaking = (np.abs(z - CARRY_Z) > 0.002) & (t >= lift_end) & (t < run.plan.end("hold"))
    assert lift_end < t[shaking].min() < lift_end + 0.3  # moving within the amplitude's ramp: no still pause
    assert shake_end - 0.3 < t[shaking].max() < shake_end
    crossings = np.flatnonzero(np.diff(np.sign(z[(t > lift_end) & (t < shake_end)] - CARRY_Z)) > 0)
    assert len(crossings) in (SHAKE_CYCLES - 1, SHAKE_CYCLES)  # upward crossings: one per cycle


def test_contents_set_the_impacts(runs):
    by_content = {r.episode.content: r for r in runs.values()}
    counts = {c: strong(by_content[c].impacts) for c in CLASSES}
    assert counts["empty"] == 0
    assert counts["1_spacer"] >= 8 and counts["7_spacers"] > 3 * counts["1_spacer"]
    assert counts["7_nuts"] > 3 * counts["1_spacer"]


def test_one_impact_does_not_tell_one_spacer_from_seven(runs):
    one = np.concatenate([[i.amplitude for i in r.impacts] for r in runs.values() if r.episode.content == "1_spacer"])
    seven = np.concatenate([[i.amplitude for i in r.impacts] for r in runs.values()
                            if r.episode.content == "7_spacers"])
    one, seven = one[one > 0.01], seven[seven > 0.01]
    # same objects: the strong 1-spacer impacts are as strong as the 7-spacer ones; what differs is how
    # many and how often, which takes temporal context
    assert np.mean((one >= seven.min()) & (one <= seven.max())) > 0.95
    assert 0.5 < np.median(one) / np.median(seven) < 2.0


def test_metal_rings_higher_than_plastic(runs):
    def high_mode_share(content: str) -> float:  # modes above 7 kHz vs the lowest mode, per impact
        gains = np.array([i.gains for r in runs.values() if r.episode.content == content for i in r.impacts])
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


@pytest.mark.parametrize("bad", [[np.nan] * 6, [0.0] * 5, [np.inf, 0, 0, 0, 0, 0]])
def test_targets_must_be_six_finite_angles(bad):
    with pytest.raises(ValueError, match="finite"):
        World(0).set_targets(np.array(bad))


def test_the_wrist_roll_is_a_clock_from_the_lift_to_the_carrys_end():
    # one frame of joint positions tells where the arm is in the fixed timeline: the roll is 0 until the
    # lift, then rises at one constant rate for every episode until the carry ends (a replan in mid-carry
    # knows how far it is, so the pan tells the bin)
    for index in range(6):
        plan = Plan.draw(0, index)
        ep = World(0, FS).begin_episode(index)
        lift, carry = plan.start("lift"), plan.end("carry")
        rate = ROLL_DEG / (carry - lift)
        for t in np.linspace(0, lift, 7):
            assert expert_action(ep, ep.start_time + t, 0)[4] == 0.0
        for t in np.linspace(lift, carry, 9):
            assert expert_action(ep, ep.start_time + t, 0)[4] == pytest.approx(rate * (t - lift))
        assert rate == pytest.approx(ROLL_DEG / (Plan.draw(0, 0).end("carry") - Plan.draw(0, 0).start("lift")))
        assert expert_action(ep, ep.start_time + sum(plan.durations), 0)[4] == 0.0  # home again


def test_the_shakes_phase_is_a_linear_function_of_the_measured_joints():
    # what a policy sees is one frame of the joints the servos reached: during the shake at full amplitude
    # a linear map of them gives the phase's sine and cosine, to a few degrees (the box at one pose, as the
    # recipe has it). A vertical stroke alone gives only the sine: measured, 45 deg mean and 170 deg worst,
    # since going up and coming down look alike.
    rows, times = [], []
    for index in range(6):
        world = World(0, FS, box_spread=0.0)
        ep = world.begin_episode(index)
        plan = Plan.draw(0, index)
        while world.time - ep.start_time < plan.end("shake"):
            world.set_targets(expert_action(ep, world.time, 0))
            world.step(1 / 30)
            u = world.time - ep.start_time - plan.start("shake")
            if SHAKE_RAMP_S + 0.1 < u < SHAKE_S - SHAKE_RAMP_S - 0.1:
                rows.append(world.joints()[:5])
                times.append(u)
    angle = 2 * math.pi * SHAKE_HZ * np.array(times)
    x = np.column_stack([np.array(rows), np.ones(len(rows))])
    fit, *_ = np.linalg.lstsq(x, np.column_stack([np.sin(angle), np.cos(angle)]), rcond=None)
    residual = np.abs(np.angle(np.exp(1j * (np.arctan2(*(x @ fit).T) - angle))))
    assert len(rows) > 200
    assert np.degrees(residual).mean() < 10 and np.degrees(residual).max() < 30, np.degrees(residual).max()


if __name__ == "__main__":
    impact_counts(Path(sys.argv[1]))
