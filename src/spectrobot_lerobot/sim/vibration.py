"""What the gripper's tactile sensor hears: box contents bouncing, motors whining, a noise floor.

Physics kept to what makes the four classes differ the way they do on the real robot (docs/simulation.md):
- each object in the box is a point mass bouncing between the box floor and lid while the box is shaken;
  an impact's strength is mass x relative speed; plastic is soft (long contact: mostly low modes), metal is
  hard (short contact: all modes up to ~20 kHz and beyond);
- every impact rings the gripper's structural modes (constant Q: higher modes die faster);
- each moving joint adds gear whine at a pitch proportional to its speed plus broadband motor noise;
- a white sensor noise floor, index-exact as in the simulated source.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..sources.simulated import noise_floor

MODES_HZ = np.array([1_850.0, 4_300.0, 7_600.0, 12_500.0, 23_000.0, 41_000.0, 61_000.0])
MODE_GAIN = np.array([1.0, 0.8, 0.9, 0.6, 0.5, 0.35, 0.25])
MODE_Q = 25.0
RING_S = 0.03  # an impact is synthesised over this span (all modes are > 40 dB down by then)
RING_GROUP_VALUES = 32_768  # impacts x samples x modes computed at once: temporaries that stay in cache
IMPACT_GAIN = 20.0  # g per (kg m/s): a 6.5 g nut hitting at 0.5 m/s rings at ~0.07 g
MIN_IMPACT_SPEED = 0.01  # m/s: below this the object is resting, not hitting


@dataclass(frozen=True)
class Material:
    name: str
    mass_kg: float
    contact_s: float  # contact duration: the force pulse low-passes the modes at ~1/contact_s
    restitution: float


PLASTIC_SPACER = Material("plastic spacer", 0.0025, 4e-4, 0.35)
METAL_NUT = Material("metallic nut", 0.0065, 4e-5, 0.55)

#: The paper's four box contents: (material, count).
CONTENTS: dict[str, tuple[Material | None, int]] = {
    "empty": (None, 0),
    "1_spacer": (PLASTIC_SPACER, 1),
    "7_spacers": (PLASTIC_SPACER, 7),
    "7_nuts": (METAL_NUT, 7),
}


@dataclass
class Impact:
    time: float  # s, world time
    amplitude: float  # g
    gains: np.ndarray  # per mode
    phases: np.ndarray


class Rattle:
    """The contents of one box: objects bouncing in a gap between floor and lid, in the box's frame."""

    GAP_M = 0.02
    G = 9.81

    def __init__(self, content: str, rng: np.random.Generator) -> None:
        material, count = CONTENTS[content]
        self.material = material
        self.rng = rng
        # per object, as Python floats: at most seven, stepped every 1 ms, where numpy's per-call cost
        # would be most of the work (the same IEEE operations either way)
        self.height = [0.0] * count  # above the floor, m
        self.speed = [0.0] * count  # upward, m/s, relative to the box
        # objects differ a little (shape, where they sit), so seven never bounce in lockstep
        self.restitution = ((material.restitution if material else 0.0) * rng.uniform(0.8, 1.2, count)).tolist()
        self.gap = (self.GAP_M * rng.uniform(0.85, 1.15, count)).tolist()

    def step(self, box_accel: float, t: float, dt: float) -> list[Impact]:
        """Advance dt with the box accelerating upward at box_accel (m/s^2); return impacts."""
        if self.material is None:
            return []
        relative_accel = -self.G - box_accel  # in the box's frame
        dv = relative_accel * dt
        height, speed, gap = self.height, self.speed, self.gap
        impacts: list[Impact] = []
        for i in range(len(height)):
            # an object on the floor only leaves it when the box drops faster than gravity
            if height[i] <= 0 and speed[i] <= 0 and not relative_accel > 0:
                continue
            speed[i] += dv
            height[i] += speed[i] * dt
            floor = height[i] <= 0
            if not floor and height[i] < gap[i]:
                continue
            v = abs(speed[i])
            height[i] = 0.0 if floor else gap[i]
            speed[i] = (1 if floor else -1) * self.restitution[i] * v
            if floor and v < MIN_IMPACT_SPEED:
                speed[i] = 0.0  # settles on the floor
                continue
            impacts.append(self._impact(t, v))
        return impacts

    def _impact(self, t: float, speed: float) -> Impact:
        m = self.material
        assert m is not None
        pulse = 1.0 / (1.0 + (MODES_HZ * m.contact_s * 2.0) ** 2)  # half-sine force pulse, low-passed
        gains = MODE_GAIN * pulse * self.rng.uniform(0.6, 1.0, len(MODES_HZ))
        amp = IMPACT_GAIN * m.mass_kg * speed * self.rng.lognormal(0.0, 0.25)
        return Impact(t + self.rng.uniform(0, 2e-4), amp, gains, self.rng.uniform(0, 2 * np.pi, len(MODES_HZ)))


class SensorSynth:
    """Turns impacts and joint speeds into the sensor's samples, block by block, phase-continuously."""

    WHINE_HZ_PER_DEG_S = 8.0  # gear mesh pitch per joint speed: motor noise sits low, mostly < 2 kHz
    WHINE_G_PER_DEG_S = 1.5e-6
    MOTOR_NOISE_DENSITY_PER_DEG_S = 1e-15  # g^2/Hz per (deg/s)^2

    def __init__(self, sample_rate: float, seed: int, n_joints: int, stream: int = 0) -> None:
        self.fs = float(sample_rate)
        self.seed = int(seed)
        self.stream = int(stream)  # noise realisation: worlds of one seed on other streams hear other noise
        self.index = 0  # next sample index
        self._phase = np.zeros(n_joints)
        self._active: list[Impact] = []
        self._modes = 0.45 * self.fs > MODES_HZ  # modes the sample rate can represent
        self._decay = MODE_Q / (np.pi * MODES_HZ)

    def render(self, n: int, t0: float, joint_speed: np.ndarray, impacts: list[Impact]) -> np.ndarray:
        """The next n samples (starting at world time t0); joint_speed (deg/s) held over the block."""
        fs = self.fs
        x = noise_floor(self.seed, self.stream, self.index, n, fs)
        t = t0 + np.arange(n) / fs
        speed = np.abs(joint_speed)
        # gear whine: one tone per joint at a pitch proportional to its speed, phase-continuous
        for j, w in enumerate(speed):
            f = self.WHINE_HZ_PER_DEG_S * w
            if w < 1.0 or f >= 0.45 * fs:
                continue
            phase = self._phase[j] + 2 * np.pi * f * np.arange(1, n + 1) / fs
            x += self.WHINE_G_PER_DEG_S * w * (np.sin(phase) + 0.4 * np.sin(2 * phase))
            self._phase[j] = phase[-1] % (2 * np.pi)
        density = self.MOTOR_NOISE_DENSITY_PER_DEG_S * float(np.sum(speed ** 2))
        if density > 0:
            x += noise_floor(self.seed + 1, self.stream, self.index, n, fs, density=density)
        # impacts ring the gripper's modes; rings started in earlier blocks carry on
        self._active = [i for i in self._active + impacts if i.time + RING_S > t0]
        if self._active and n:
            x = self._ring(x, t)
        self.index += n
        return x

    def _ring(self, x: np.ndarray, t: np.ndarray) -> np.ndarray:
        """x plus every active impact's ring over its span [time, time + RING_S) of the block's times t. Many
        impacts at once (a shaken box of seven has ~180 ringing), in groups small enough for the CPU's cache,
        added in their order, as one at a time would."""
        m, active = self._modes, self._active
        if not m.any():  # a sample rate below the lowest mode's: nothing rings
            return x
        times = np.array([i.time for i in active])[:, None]
        amps = np.array([i.amplitude for i in active])[:, None]
        gains = np.array([i.gains for i in active])[:, m][:, None, :]
        phases = np.array([i.phases for i in active])[:, m][:, None, :]
        omega, decay = 2 * np.pi * MODES_HZ[m], self._decay[m]
        group = max(1, RING_GROUP_VALUES // (len(t) * int(m.sum())))
        for a in range(0, len(active), group):
            b = a + group
            tt = (t[None, :] - times[a:b])[:, :, None]  # (impacts, samples, 1)
            ring = gains[a:b] * np.exp(-tt / decay) * np.sin(omega * tt + phases[a:b])
            alive = (t[None, :] >= times[a:b]) & (t[None, :] < times[a:b] + RING_S)
            rows = np.where(alive, amps[a:b] * np.sum(ring, axis=2), 0.0)
            x = np.add.reduce(np.concatenate((x[None, :], rows)), axis=0)  # row by row, from x
        return x
