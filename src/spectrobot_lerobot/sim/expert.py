"""The scripted demonstrator: reach, grasp, lift, shake, hold still, carry to the content's bin, release.

It knows the box's content (as the human operator of the paper's demonstrations did) but uses it only
from the carry on: everything before the carry (timing, shake, grasp point, the hold) is drawn from
(seed, episode) alone, so actions, joints and the top camera are identical for the four contents until
the decision. It moves as a trained operator does, so that a policy which sees one frame of joint
positions can learn it: only the durations before the lift, the grasp point and the shake's amplitude vary
per episode; from the lift on, the timeline is fixed (lift, then at once a shake of one frequency and
cycle count, a still hold of fixed length, and a carry that goes straight to its bin in a fixed time).
Two things make "where am I in it" readable from one frame:
- the wrist rolls steadily from the lift's start to the carry's end: a clock in the joint positions;
- the shake is a circle in the arm's vertical plane (up-down and in-out a quarter cycle apart), so the
  shake's phase is where the tip is on the circle; a purely vertical shake looks the same going up and
  coming down.
Pure function of the episode and the time since the box appeared, so the teleoperator, the env, the
dataset generator and the tests share it. The timeline is in docs/simulation.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .world import BIN_PAN_DEG, BIN_R, HOME, HOME_PITCH, HOME_TIP, Episode, bin_center, reach

OPEN, CLOSED = 80.0, 5.0
HOVER_Z, GRASP_Z, CARRY_Z, DROP_Z = 0.09, 0.035, 0.12, 0.10  # tip heights, m
GRASP_PITCH, CARRY_PITCH = 180.0, 135.0  # gripper vertical to grasp; tilted once lifted (keeps the wrist in reach)
#: The shake: vertical, one frequency and one cycle count for every episode (a phase the policy can keep),
#: starting the moment the lift ends; only its amplitude (m) is drawn per episode. amplitude x (2 pi f)^2
#: is 1.9-2.1 g, so the contents leave the box floor on every cycle (and the box reaches >= 1.5 g through
#: the servo's attenuation).
SHAKE_M = (0.040, 0.046)
SHAKE_HZ = 3.4
SHAKE_CYCLES = 8
SHAKE_S = SHAKE_CYCLES / SHAKE_HZ  # 2.35 s
SHAKE_RAMP_S = 0.35  # smooth (C2) ramp of the shake amplitude at both ends
#: The shake's in-out (radial) amplitude over its vertical one: a quarter cycle behind, it turns the
#: vertical stroke into an ellipse whose angle is the shake's phase. Only vertical motion rattles.
SHAKE_RADIAL = 0.5
#: The wrist roll's clock: 0 deg before the lift, rising at a constant rate to ROLL_DEG when the carry
#: ends (so a replan in mid-carry knows how far the carry is, and its pan which bin it heads for), kept
#: through the release, back to 0 on the way home.
ROLL_DEG = 90.0
#: The still hold between the end of the shake and the carry (s): longer than the short window (0.36 s at
#: 20 kS/s, n_FFT 64) plus the contents' settling (< 0.2 s), so a short-window image no longer holds the
#: shake when the bin is chosen, while the reference window (2.87 s) still does.
HOLD_S = 1.0
#: The carry goes straight to its bin: pan and radius each follow one C2 move of CARRY_S, so the bin shows
#: in the motion from the carry's first frame (the decision is the policy's own action).
CARRY_S = 1.5
#: Nominal phase durations (s). Only those before the lift vary (+-15 % per episode): from the lift on,
#: what comes next follows from the arm's position.
PHASES = (("reach", 1.1), ("descend", 0.7), ("close", 0.5), ("lift", 1.4), ("shake", SHAKE_S), ("hold", HOLD_S),
          ("carry", CARRY_S), ("lower", 0.6), ("open", 0.5), ("return", 1.2))
PHASE_NAMES = tuple(name for name, _ in PHASES)
VARIED = ("reach", "descend", "close")


@dataclass(frozen=True)
class Plan:
    """One episode's timing and style, drawn from the episode's seed (never from its content)."""

    durations: tuple[float, ...]  # one per PHASES entry
    shake_m: float  # vertical shake amplitude
    offset: tuple[float, float]  # grasp point offset on the box, m
    shake_hz: float = SHAKE_HZ

    @staticmethod
    def draw(seed: int, episode: int) -> Plan:
        rng = np.random.default_rng([seed, episode, 41])
        durations = tuple(float(d * rng.uniform(0.85, 1.15)) if name in VARIED else d for name, d in PHASES)
        shake_m = float(rng.uniform(*SHAKE_M))
        offset = (float(rng.normal(0, 0.004)), float(rng.normal(0, 0.004)))
        return Plan(durations, shake_m, offset)

    def carry_pan_deg(self, content: str, origin: np.ndarray) -> float:
        grasp_pan = math.degrees(math.atan2(origin[1] + self.offset[1], origin[0] + self.offset[0]))
        return BIN_PAN_DEG[content] - grasp_pan

    def start(self, phase: str) -> float:
        """Seconds after the box appeared at which `phase` begins."""
        return sum(self.durations[:PHASE_NAMES.index(phase)])

    @cached_property
    def ends(self) -> np.ndarray:
        """Seconds after the box appeared at which each phase ends."""
        return np.cumsum(self.durations)

    def phase_index(self, elapsed: float) -> int:
        """The index in PHASES of the phase at `elapsed` s after the box appeared (len(PHASES): done)."""
        return int(np.searchsorted(self.ends, elapsed, side="right"))

    def end(self, phase: str) -> float:
        return self.start(phase) + self.durations[PHASE_NAMES.index(phase)]

    @property
    def decision(self) -> float:
        """When the carry to the content's bin starts: the first moment the content matters."""
        return self.start("carry")

    @property
    def shake_peak_accel(self) -> float:
        """The commanded shake's peak vertical acceleration, m/s^2: amplitude x (2 pi f)^2."""
        return self.shake_m * (2 * math.pi * self.shake_hz) ** 2


def _ease(u: float) -> float:
    u = min(max(u, 0.0), 1.0)
    return u * u * (3 - 2 * u)


def _smoother(u: float) -> float:
    """0..1 with zero first and second derivatives at both ends (no acceleration step)."""
    u = min(max(u, 0.0), 1.0)
    return u * u * u * (u * (6 * u - 15) + 10)


def waypoints(ep: Episode, plan: Plan) -> list[tuple[float, ...]]:
    """(x, y, z, gripper, pitch) at the end of each phase, the first entry being the start (the wrist
    roll is the clock of `expert_point`)."""
    gx, gy = ep.origin[0] + plan.offset[0], ep.origin[1] + plan.offset[1]
    bx, by = bin_center(ep.content)
    lifted = (gx, gy, CARRY_Z, CLOSED, CARRY_PITCH)
    return [
        (*HOME_TIP, OPEN, HOME_PITCH),
        (gx, gy, HOVER_Z, OPEN, GRASP_PITCH),  # reach
        (gx, gy, GRASP_Z, OPEN, GRASP_PITCH),  # descend
        (gx, gy, GRASP_Z, CLOSED, GRASP_PITCH),  # close
        lifted,  # lift
        lifted,  # shake (around this point)
        lifted,  # hold
        (bx, by, CARRY_Z, CLOSED, CARRY_PITCH),  # carry: the only phase whose target depends on the content
        (bx, by, DROP_Z, CLOSED, CARRY_PITCH),  # lower
        (bx, by, DROP_Z, OPEN, CARRY_PITCH),  # open
        (*HOME_TIP, OPEN, HOME_PITCH),  # return
    ]


def expert_point(ep: Episode, now: float, seed: int) -> tuple[float, ...]:
    """The commanded tip (x, y, z, gripper, pitch) and wrist roll (deg) at world time `now`."""
    plan = Plan.draw(seed, ep.index)
    points = waypoints(ep, plan)
    durations, ends = plan.durations, plan.ends
    elapsed = now - ep.start_time
    phase = plan.phase_index(elapsed)
    if phase >= len(ends):
        return (*points[-1], 0.0)  # done: hold at home
    t = elapsed - (ends[phase - 1] if phase else 0.0)
    duration = durations[phase]
    u = _ease(t / duration) if duration > 0 else 1.0
    a, b = np.array(points[phase]), np.array(points[phase + 1])
    x, y, z, grip, pitch = a + (b - a) * u
    name = PHASE_NAMES[phase]
    if name == "shake":  # a circle in the vertical plane, hard enough that the contents leave the box floor
        ramp = plan.shake_m * _smoother(min(t, duration - t) / SHAKE_RAMP_S)
        angle = 2 * math.pi * plan.shake_hz * t
        z += ramp * math.sin(angle)
        r = math.hypot(x, y)
        scale = (r + SHAKE_RADIAL * ramp * math.cos(angle)) / r
        x, y = x * scale, y * scale
    elif name == "carry":  # pan and radius to the content's bin in one C2 move each, from the first frame
        pan_deg = plan.carry_pan_deg(ep.content, ep.origin)
        v = _smoother(t / duration)
        pan = math.atan2(a[1], a[0]) + math.radians(pan_deg) * v
        r0 = math.hypot(a[0], a[1])
        r = r0 + (BIN_R - r0) * v
        x, y = r * math.cos(pan), r * math.sin(pan)
    return (x, y, z, grip, pitch, _roll(plan, elapsed))


def _roll(plan: Plan, elapsed: float) -> float:
    """The wrist roll's clock (deg): steady from the lift's start to the carry's end, home on the return."""
    start, stop = plan.start("lift"), plan.end("carry")
    if elapsed < plan.start("return"):
        return ROLL_DEG * min(max((elapsed - start) / (stop - start), 0.0), 1.0)
    return ROLL_DEG * (1.0 - _ease((elapsed - plan.start("return")) / plan.durations[-1]))


def expert_action(ep: Episode | None, now: float, seed: int) -> np.ndarray:
    """Joint targets (6, deg) for world time `now` (home when there is no box)."""
    if ep is None:
        return HOME.copy()
    return _joints(expert_point(ep, now, seed))


def _joints(point: tuple[float, ...]) -> np.ndarray:
    x, y, z, grip, pitch, roll = point
    q = np.empty(6)
    q[:4] = reach(x, y, z, pitch)
    q[4] = roll
    q[5] = grip
    return q
