"""The scripted demonstrator: reach, grasp, lift, shake, carry to the content's bin, release, return.

It knows the box's content (as the human operator of the paper's demonstrations did) and varies its
timing, shake and waypoints from episode to episode like a person would. Pure function of the world
state and the time since the box appeared, so the teleoperator and tests share it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .world import HOME, HOME_TIP, Episode, bin_center, reach

OPEN, CLOSED = 80.0, 5.0
CARRY_Z, HOVER_Z, GRASP_Z, DROP_Z = 0.16, 0.11, 0.035, 0.10


@dataclass(frozen=True)
class Plan:
    """One episode's timing and style, drawn from the episode's seed."""

    durations: tuple[float, ...]  # reach, descend, close, lift, shake, carry, lower, open, return
    shake_hz: float
    shake_m: float  # vertical shake amplitude
    offset: tuple[float, float]  # grasp point offset on the box, m

    @staticmethod
    def draw(seed: int, episode: int) -> Plan:
        rng = np.random.default_rng([seed, episode, 31])
        base = (1.2, 0.8, 0.5, 0.8, 2.6, 1.5, 0.6, 0.5, 1.2)
        return Plan(tuple(float(d * rng.uniform(0.85, 1.15)) for d in base), float(rng.uniform(2.6, 3.4)),
                    float(rng.uniform(0.026, 0.034)), (float(rng.normal(0, 0.004)), float(rng.normal(0, 0.004))))

    @property
    def total(self) -> float:
        return sum(self.durations)


def _ease(u: float) -> float:
    u = min(max(u, 0.0), 1.0)
    return u * u * (3 - 2 * u)


def expert_action(ep: Episode | None, now: float, seed: int) -> np.ndarray:
    """Joint targets (6, deg) for world time `now` (home when there is no box)."""
    if ep is None:
        return HOME.copy()
    plan = Plan.draw(seed, ep.index)
    gx, gy = ep.origin[0] + plan.offset[0], ep.origin[1] + plan.offset[1]
    bx, by = bin_center(ep.content)
    # Cartesian waypoints (x, y, z, gripper) at the end of each phase
    points = [
        (*HOME_TIP, OPEN),
        (gx, gy, HOVER_Z, OPEN),  # reach
        (gx, gy, GRASP_Z, OPEN),  # descend
        (gx, gy, GRASP_Z, CLOSED),  # close
        (gx, gy, CARRY_Z, CLOSED),  # lift
        (gx, gy, CARRY_Z, CLOSED),  # shake
        (bx, by, CARRY_Z, CLOSED),  # carry
        (bx, by, DROP_Z, CLOSED),  # lower
        (bx, by, DROP_Z, OPEN),  # open
        (*HOME_TIP, OPEN),  # return
    ]
    ends = np.cumsum(plan.durations)
    elapsed = now - ep.start_time
    phase = int(np.searchsorted(ends, elapsed, side="right"))
    if phase >= len(ends):
        return _joints(points[-1])  # done: hold at home
    t = elapsed - (ends[phase - 1] if phase else 0.0)
    u = _ease(t / plan.durations[phase])
    a, b = np.array(points[phase]), np.array(points[phase + 1])
    x, y, z, grip = a + (b - a) * u
    if phase == 4:  # shake: up and down, hard enough that the contents leave the box floor
        ramp = min(1.0, t / 0.3, (plan.durations[4] - t) / 0.3)
        z += plan.shake_m * ramp * math.sin(2 * math.pi * plan.shake_hz * t)
    return _joints((x, y, z, grip))


def _joints(point: tuple[float, ...]) -> np.ndarray:
    x, y, z, grip = point
    q = np.empty(6)
    q[:4] = reach(x, y, z)
    q[4] = 0.0
    q[5] = grip
    return q
