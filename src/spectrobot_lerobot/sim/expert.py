"""The scripted demonstrator: reach, grasp, lift, shake, hold still, carry to the content's bin, release.

It knows the box's content (as the human operator of the paper's demonstrations did) but uses it only
from the carry on: everything before the carry (timing, shake, grasp point, the hold) is drawn from
(seed, episode) alone, so actions, joints and the top camera are identical for the four contents until
the decision. It varies its timing, shake and waypoints from episode to episode like a person would.
Pure function of the episode and the time since the box appeared, so the teleoperator, the env, the
dataset generator and the tests share it. The timeline is in docs/simulation.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .world import BIN_PAN_DEG, BIN_R, HOME, HOME_PITCH, HOME_TIP, Episode, bin_center, reach

OPEN, CLOSED = 80.0, 5.0
HOVER_Z, GRASP_Z, CARRY_Z, DROP_Z = 0.09, 0.035, 0.12, 0.10  # tip heights, m
GRASP_PITCH, CARRY_PITCH = 180.0, 135.0  # gripper vertical to grasp; tilted once lifted (keeps the wrist in reach)
#: Phase names and their nominal durations (s); each varies by +-15 % per episode, the hold is drawn apart
#: and the carry's length follows from the bin's direction (CARRY_DEG_S).
PHASES = (("reach", 1.1), ("descend", 0.7), ("close", 0.5), ("lift", 0.8), ("shake", 2.6), ("hold", 0.0),
          ("carry", 0.0), ("lower", 0.6), ("open", 0.5), ("return", 1.2))
PHASE_NAMES = tuple(name for name, _ in PHASES)
#: The shake: vertical, amplitude (m) and frequency (Hz) drawn per episode. amplitude x (2 pi f)^2 is
#: 1.7-2.2 g, so the contents leave the box floor on every cycle (and the box reaches >= 1.5 g through the
#: servo's and the control rate's attenuation).
SHAKE_M = (0.040, 0.046)
SHAKE_HZ = (3.25, 3.5)
SHAKE_RAMP_S = 0.35  # smooth (C2) ramp of the shake amplitude at both ends
#: The still hold between the end of the shake and the carry (s): longer than the short windows (0.36 s)
#: plus the contents' settling (< 0.2 s) plus the recipes' commit horizon (n_action_steps = 10 at
#: 30 fps: 0.33 s), so a short-window image no longer holds the shake when the bin is chosen.
HOLD_S = (1.25, 1.65)
#: The carry pans at one speed profile whatever the bin (smooth ramp up, cruise, ramp down), and moves
#: radially to the bins' circle over a fixed CARRY_RADIAL_S, so for its first second (the nearest bin is
#: reached later) the motors sound the same for every content: only the shake tells the contents apart.
CARRY_DEG_S = 32.0
CARRY_RAMP_S = 0.35
CARRY_RADIAL_S = 1.2

@dataclass(frozen=True)
class Plan:
    """One episode's timing and style, drawn from the episode's seed (never from its content)."""

    durations: tuple[float, ...]  # one per PHASES entry
    shake_hz: float
    shake_m: float  # vertical shake amplitude
    offset: tuple[float, float]  # grasp point offset on the box, m

    @staticmethod
    def draw(seed: int, episode: int) -> Plan:
        rng = np.random.default_rng([seed, episode, 31])
        durations = [float(d * rng.uniform(0.85, 1.15)) for _, d in PHASES]
        shake_hz, shake_m = float(rng.uniform(*SHAKE_HZ)), float(rng.uniform(*SHAKE_M))
        offset = (float(rng.normal(0, 0.004)), float(rng.normal(0, 0.004)))
        durations[PHASE_NAMES.index("hold")] = float(np.random.default_rng([seed, episode, 37]).uniform(*HOLD_S))
        return Plan(tuple(durations), shake_hz, shake_m, offset)

    def durations_for(self, content: str, origin: np.ndarray) -> tuple[float, ...]:
        """The phase durations for a box of `content` that appeared at `origin`: the carry's follows
        from the pan angle to the content's bin."""
        carry = carry_duration(self.carry_pan_deg(content, origin))
        return tuple(carry if name == "carry" else d for name, d in zip(PHASE_NAMES, self.durations, strict=True))

    def carry_pan_deg(self, content: str, origin: np.ndarray) -> float:
        grasp_pan = math.degrees(math.atan2(origin[1] + self.offset[1], origin[0] + self.offset[0]))
        return BIN_PAN_DEG[content] - grasp_pan

    def start(self, phase: str) -> float:
        """Seconds after the box appeared at which `phase` begins (phases up to the carry: they do not
        depend on the content)."""
        index = PHASE_NAMES.index(phase)
        if index > PHASE_NAMES.index("carry"):
            raise ValueError(f"the start of {phase!r} depends on the content: use durations_for()")
        return sum(self.durations[:index])

    def end(self, phase: str) -> float:
        if PHASE_NAMES.index(phase) >= PHASE_NAMES.index("carry"):
            raise ValueError(f"the end of {phase!r} depends on the content: use durations_for()")
        return self.start(phase) + self.durations[PHASE_NAMES.index(phase)]

    @property
    def decision(self) -> float:
        """When the carry to the content's bin starts: the first moment the content matters."""
        return self.start("carry")

    @property
    def shake_peak_accel(self) -> float:
        """The commanded shake's peak vertical acceleration, m/s^2: amplitude x (2 pi f)^2."""
        return self.shake_m * (2 * math.pi * self.shake_hz) ** 2


def carry_duration(pan_deg: float) -> float:
    """How long the carry takes for a pan of `pan_deg` (ramps of CARRY_RAMP_S cover half their speed's
    distance each)."""
    cruise = abs(pan_deg) - CARRY_DEG_S * CARRY_RAMP_S
    return 2 * CARRY_RAMP_S + max(cruise, 0.0) / CARRY_DEG_S


def carry_progress(t: float, pan_deg: float) -> float:
    """Degrees panned `t` s into the carry: the same profile for every bin until the nearest is near."""
    v, ramp = CARRY_DEG_S, CARRY_RAMP_S
    total, duration = abs(pan_deg), carry_duration(pan_deg)

    def ramp_distance(tau: float) -> float:  # integral of v * smootherstep(tau / ramp)
        u = min(max(tau / ramp, 0.0), 1.0)
        return v * ramp * (u ** 6 - 3 * u ** 5 + 2.5 * u ** 4)

    if t >= duration:
        return total
    if t > duration - ramp:  # slowing down into the bin
        return total - ramp_distance(duration - t)
    if t < ramp:
        return ramp_distance(t)
    return v * ramp / 2 + v * (t - ramp)


def _ease(u: float) -> float:
    u = min(max(u, 0.0), 1.0)
    return u * u * (3 - 2 * u)


def _smoother(u: float) -> float:
    """0..1 with zero first and second derivatives at both ends (no acceleration step)."""
    u = min(max(u, 0.0), 1.0)
    return u * u * u * (u * (6 * u - 15) + 10)


def waypoints(ep: Episode, plan: Plan) -> list[tuple[float, ...]]:
    """(x, y, z, gripper, pitch) at the end of each phase, the first entry being the start."""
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
    """The commanded tip (x, y, z, gripper, pitch) at world time `now`."""
    plan = Plan.draw(seed, ep.index)
    points = waypoints(ep, plan)
    durations = plan.durations_for(ep.content, ep.origin)
    ends = np.cumsum(durations)
    elapsed = now - ep.start_time
    phase = int(np.searchsorted(ends, elapsed, side="right"))
    if phase >= len(ends):
        return points[-1]  # done: hold at home
    t = elapsed - (ends[phase - 1] if phase else 0.0)
    duration = durations[phase]
    u = _ease(t / duration) if duration > 0 else 1.0
    a, b = np.array(points[phase]), np.array(points[phase + 1])
    x, y, z, grip, pitch = a + (b - a) * u
    name = PHASE_NAMES[phase]
    if name == "shake":  # up and down, hard enough that the contents leave the box floor
        ramp = _smoother(min(t, duration - t) / SHAKE_RAMP_S)
        z += plan.shake_m * ramp * math.sin(2 * math.pi * plan.shake_hz * t)
    elif name == "carry":  # pan at the common speed profile, radius to the bins' circle in a fixed time
        pan_deg = plan.carry_pan_deg(ep.content, ep.origin)
        pan = math.atan2(a[1], a[0]) + math.copysign(math.radians(carry_progress(t, pan_deg)), pan_deg)
        r0 = math.hypot(a[0], a[1])
        r = r0 + (BIN_R - r0) * _ease(t / CARRY_RADIAL_S)
        x, y = r * math.cos(pan), r * math.sin(pan)
    return (x, y, z, grip, pitch)


def expert_action(ep: Episode | None, now: float, seed: int) -> np.ndarray:
    """Joint targets (6, deg) for world time `now` (home when there is no box)."""
    if ep is None:
        return HOME.copy()
    return _joints(expert_point(ep, now, seed))


def _joints(point: tuple[float, ...]) -> np.ndarray:
    x, y, z, grip, pitch = point
    q = np.empty(6)
    q[:4] = reach(x, y, z, pitch)
    q[4] = 0.0
    q[5] = grip
    return q
