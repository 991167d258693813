"""The simulated shake-sort world: an SO-101-like arm, an opaque box with hidden contents, four bins.

The world advances in fixed physics steps (1 ms). Two drivers exist: `step(dt)` for the gym env (no
wall clock) and `sync()` for the real-time robot, which catches the world up to the wall clock; both hand
the tactile samples they produced to the world's listeners (the `sim_world` source), so the robot's
tactile camera is an ordinary spectrobot camera.

Joint targets arrive at the control rate but reach the servos at the physics rate: each new target is
approached linearly over one control period (the time since the previous target), a first-order hold.
The servo therefore follows a continuous reference, and the box's acceleration is what the commanded
motion implies; a staircase of targets would make every control tick a jerk that launches the contents,
so the sound would depend on the control rate instead of on the motion.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import cv2
import numpy as np

from ..episodes import CONTENT_CLASSES as CLASSES
from ..sources.base import DEFAULT_SAMPLE_RATE
from .vibration import Rattle, SensorSynth

JOINTS = ("shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll", "gripper")
L1, L2, L3, SHOULDER_Z = 0.116, 0.135, 0.10, 0.10  # link lengths and shoulder height, m
BIN_PAN_DEG = {"empty": 80.0, "1_spacer": 50.0, "7_spacers": -50.0, "7_nuts": -80.0}
BIN_R, BIN_RADIUS = 0.21, 0.055
BOX_HALF = 0.025
PHYSICS_DT = 1e-3
SERVO_HZ = 12.0  # position servo bandwidth
SERVO_ZETA = 0.9
MAX_SPEED = 600.0  # deg/s: the shake (1 m/s at the tip) needs ~500 deg/s at the wrist
MAX_HOLD_S = 0.1  # a target is approached over at most this long (the first one after a pause, say)
GRASP_DISTANCE = 0.035
GRASP_CLOSED = 25.0  # gripper below this holds the box
RELEASE_OPEN = 45.0


def tip_position(q: np.ndarray) -> np.ndarray:
    """Gripper tip (x, y, z) in m for joint angles q (deg): pan, then three links in a vertical plane."""
    # Python floats: the same IEEE operations as on numpy scalars (math.radians multiplies by pi/180 as
    # np.radians does), at a third of the cost; it runs twice per 1 ms physics step
    pan, a1, a2, a3 = (math.radians(v) for v in q[:4].tolist())
    r = L1 * math.sin(a1) + L2 * math.sin(a1 + a2) + L3 * math.sin(a1 + a2 + a3)
    z = SHOULDER_Z + L1 * math.cos(a1) + L2 * math.cos(a1 + a2) + L3 * math.cos(a1 + a2 + a3)
    return np.array([r * math.cos(pan), r * math.sin(pan), z])


def reach_fraction(x: float, y: float, z: float, pitch_deg: float = 180.0) -> float:
    """Shoulder-to-wrist distance over L1 + L2 for a tip pose: 1 is the stretched, singular arm."""
    p = math.radians(pitch_deg)
    r = math.hypot(x, y)
    return math.hypot(r - L3 * math.sin(p), z - SHOULDER_Z - L3 * math.cos(p)) / (L1 + L2)


def reach(x: float, y: float, z: float, pitch_deg: float = 180.0) -> np.ndarray:
    """Joint angles (first four) putting the tip at (x, y, z), gripper pitched `pitch_deg` from vertical
    (180: pointing down). Poses out of reach are clamped to the stretched arm."""
    pan = math.atan2(y, x)
    r = math.hypot(x, y)
    p = math.radians(pitch_deg)
    wr, wz = r - L3 * math.sin(p), z - SHOULDER_Z - L3 * math.cos(p)
    d = min(math.hypot(wr, wz), L1 + L2 - 1e-6)
    cos_a2 = (d * d - L1 * L1 - L2 * L2) / (2 * L1 * L2)
    a2 = math.acos(max(-1.0, min(1.0, cos_a2)))
    a1 = math.atan2(wr, wz) - math.atan2(L2 * math.sin(a2), L1 + L2 * math.cos(a2))
    a3 = p - a1 - a2
    return np.degrees([pan, a1, a2, a3])


HOME_TIP = (0.15, 0.0, SHOULDER_Z + 0.05)  # m: the rest pose, gripper open, well inside the reach
HOME_PITCH = 180.0
HOME = np.array([*reach(*HOME_TIP, HOME_PITCH), 0.0, 80.0])  # degrees; gripper 0 (closed) .. 100 (open)
BOX_R = (0.16, 0.20)  # m from the base: where a box may appear
BOX_PAN_DEG = 12.0


def bin_center(content: str) -> np.ndarray:
    pan = math.radians(BIN_PAN_DEG[content])
    return np.array([BIN_R * math.cos(pan), BIN_R * math.sin(pan)])


@dataclass
class Episode:
    """One box: its hidden content, where it is, and how it ended."""

    index: int
    content: str
    box: np.ndarray  # (x, y, z) of the box centre
    start_time: float = 0.0  # world time at which the box appeared
    origin: np.ndarray = field(default_factory=lambda: np.zeros(3))  # where it appeared
    held: bool = False
    lifted: bool = False  # was ever lifted off the table
    delivered: str | None = None  # the bin it was released over, if any
    released: bool = False
    peak_accel: float = 0.0  # the held box's largest vertical acceleration, m/s^2 (did the shake happen?)
    rattle: Rattle | None = field(default=None, repr=False)

    @property
    def success(self) -> bool:
        return self.delivered == self.content

    @property
    def peak_g(self) -> float:
        """The held box's largest vertical acceleration in g, as the labels give it."""
        return self.peak_accel / 9.81


class World:
    """Thread-safe: the robot, the expert, the tactile source and the env may use it from any thread."""

    def __init__(self, seed: int = 0, sample_rate: float = DEFAULT_SAMPLE_RATE, box_spread: float = 1.0,
                 stream: int = 0) -> None:
        """`stream` picks the sensor's noise realisation: the env makes a world per episode and gives each
        its own, so no two episodes share a noise waveform (a real-time world just keeps running)."""
        if not 0.0 <= box_spread <= 1.0:
            raise ValueError(f"box_spread={box_spread!r} is invalid: allowed 0 (the box always at the centre of "
                             "its area) .. 1 (anywhere in it)")
        self.seed = int(seed)
        self.sample_rate = float(sample_rate)
        self.box_spread = float(box_spread)
        self.lock = threading.RLock()
        self.q = HOME.copy()
        self.qd = np.zeros(len(JOINTS))
        self.target = HOME.copy()  # the latest commanded joint targets
        self._hold_from = HOME.copy()  # the servo reference moves from here to `target`
        self._hold_t0 = 0.0  # over [_hold_t0, _hold_t0 + _hold_s]
        self._hold_s = 0.0
        self._last_command: float | None = None
        self.time = 0.0
        self.episode: Episode | None = None
        self.episodes_begun = 0
        self.synth = SensorSynth(self.sample_rate, self.seed, len(JOINTS), stream)
        self._listeners: list[Callable[[np.ndarray, int, float], None]] = []
        self._wall0: float | None = None
        self._tip_v = 0.0  # vertical tip speed, for the box's acceleration
        self._tip: tuple[np.ndarray | None, np.ndarray] = (None, np.zeros(3))  # (q, its tip), of the last step
        self.box_accel = 0.0  # the box's (the tip's) vertical acceleration in the last physics step, m/s^2

    # ---- episodes -------------------------------------------------------------------------------
    def content_of(self, index: int) -> str:
        """Contents cycle through all four classes in a seeded order, every four episodes."""
        n = len(CLASSES)
        block = np.random.default_rng([self.seed, index // n, 11]).permutation(n)
        return CLASSES[int(block[index % n])]

    def begin_episode(self, index: int | None = None) -> Episode:
        """A new box at a randomised pose on the table (`box_spread` of the area); the arm stays where it is."""
        with self.lock:
            index = self.episodes_begun if index is None else int(index)
            rng = np.random.default_rng([self.seed, index, 23])
            spread, r_mid, r_half = self.box_spread, sum(BOX_R) / 2, (BOX_R[1] - BOX_R[0]) / 2
            pan = math.radians(spread * rng.uniform(-BOX_PAN_DEG, BOX_PAN_DEG))
            r = r_mid + spread * r_half * rng.uniform(-1.0, 1.0)
            box = np.array([r * math.cos(pan), r * math.sin(pan), BOX_HALF])
            content = self.content_of(index)
            self.episode = Episode(index, content, box, self.time, box.copy(), rattle=Rattle(content, rng))
            self.episodes_begun = max(self.episodes_begun, index + 1)
            return self.episode

    def reset_arm(self) -> None:
        with self.lock:
            self.q, self.qd, self.target = HOME.copy(), np.zeros(len(JOINTS)), HOME.copy()
            self._hold_from, self._hold_s, self._last_command = HOME.copy(), 0.0, None
            self._tip_v = 0.0

    # ---- commands and state -----------------------------------------------------------------
    def set_targets(self, target: np.ndarray) -> None:
        """New joint targets (deg). The servo reference moves to them linearly over one control period,
        taken as the world time since the previous command (at most MAX_HOLD_S)."""
        target = np.asarray(target, dtype=np.float64)
        if target.shape != (len(JOINTS),) or not np.all(np.isfinite(target)):
            raise ValueError(f"joint targets must be {len(JOINTS)} finite numbers (deg), got {target!r}")
        with self.lock:
            period = 0.0 if self._last_command is None else self.time - self._last_command
            self._hold_from = self._reference()
            self._hold_t0, self._hold_s = self.time, min(max(period, 0.0), MAX_HOLD_S)
            self._last_command = self.time
            self.target = np.clip(target, -180.0, 180.0)
            self.target[5] = np.clip(self.target[5], 0.0, 100.0)

    def reference(self) -> np.ndarray:
        """What the servos aim at now: on the way from the previous target to the latest one."""
        with self.lock:
            return self._reference()

    def _reference(self) -> np.ndarray:
        if self._hold_s <= 0.0:
            return self.target.copy()
        u = min(max((self.time - self._hold_t0) / self._hold_s, 0.0), 1.0)
        return self._hold_from + (self.target - self._hold_from) * u

    def joints(self) -> np.ndarray:
        with self.lock:
            return self.q.copy()

    def tip(self) -> np.ndarray:
        with self.lock:
            return tip_position(self.q)

    def add_listener(self, fn: Callable[[np.ndarray, int, float], None]) -> None:
        with self.lock:
            self._listeners.append(fn)

    def remove_listener(self, fn: Callable[[np.ndarray, int, float], None]) -> None:
        with self.lock:
            if fn in self._listeners:
                self._listeners.remove(fn)

    # ---- advancing ----------------------------------------------------------------------------
    def sync(self) -> None:
        """Catch the world up to the wall clock (the real-time robot's driver)."""
        with self.lock:
            now = time.monotonic()
            if self._wall0 is None:
                self._wall0 = now - self.time
            behind = now - self._wall0 - self.time
            if behind > 1.0:  # nobody drove the world for a while: don't replay it, skip ahead
                self._wall0 = now - self.time
                behind = 0.0
            if behind >= PHYSICS_DT:
                self.step(behind)

    def idle(self, seconds: float) -> np.ndarray:
        """Run `seconds` of world time at once (the arm as commanded, no new box) and re-anchor the wall
        clock, so a real-time driver continues from here: a sensor history that existed before connect."""
        with self.lock:
            samples = self.step(seconds) if seconds > 0 else np.empty(0)
            self._wall0 = None
            return samples

    def step(self, dt: float) -> np.ndarray:
        """Advance dt seconds; returns (and hands to listeners) the tactile samples of that span."""
        with self.lock:
            first_index, t0 = self.synth.index, self.time
            n_target = int(round((self.time + dt) * self.sample_rate)) - first_index
            steps = max(1, int(round(dt / PHYSICS_DT)))
            impacts = []
            speeds = np.zeros(len(JOINTS))
            for _ in range(steps):
                impacts += self._physics(dt / steps)
                speeds += np.abs(self.qd)
            samples = self.synth.render(max(n_target, 0), t0, speeds / steps, impacts)
            for fn in list(self._listeners):
                fn(samples, first_index, t0)
            return samples

    def _physics(self, dt: float) -> list:
        w = 2 * math.pi * SERVO_HZ
        acc = w * w * (self._reference() - self.q) - 2 * SERVO_ZETA * w * self.qd
        qd = self.qd + acc * dt
        self.qd = np.minimum(np.maximum(qd, -MAX_SPEED, out=qd), MAX_SPEED, out=qd)  # np.clip, without its wrappers
        # the tip before this step: the last step's, unless q was set since (reset_arm)
        z_before = (self._tip[1] if self._tip[0] is self.q else tip_position(self.q))[2]
        self.q = self.q + self.qd * dt
        tip = tip_position(self.q)
        self._tip = (self.q, tip)
        v = (tip[2] - z_before) / dt
        box_accel = (v - self._tip_v) / dt
        self._tip_v = v
        self.box_accel = box_accel
        self.time += dt
        ep = self.episode
        if ep is None:
            return []
        gripper = self.q[5]
        if not ep.held and not ep.released and gripper < GRASP_CLOSED and np.linalg.norm(tip - ep.box) < GRASP_DISTANCE:
            ep.held = True
        if ep.held:
            ep.box = tip.copy()
            ep.peak_accel = max(ep.peak_accel, abs(box_accel))
            ep.lifted |= bool(tip[2] > BOX_HALF + 0.03)
            if gripper > RELEASE_OPEN:
                self._release(ep)
        if ep.held and ep.rattle is not None:
            return ep.rattle.step(box_accel, self.time, dt)
        return []

    def _release(self, ep: Episode) -> None:
        ep.held, ep.released = False, True
        ep.box = np.array([ep.box[0], ep.box[1], BOX_HALF])
        for name in CLASSES:
            if np.linalg.norm(ep.box[:2] - bin_center(name)) < BIN_RADIUS:
                ep.delivered = name

    # ---- the top camera -------------------------------------------------------------------------
    def render_top(self, height: int = 96, width: int = 128) -> np.ndarray:
        """A top-down RGB view of the table: bins (identical), box (opaque), arm. Contents are invisible."""
        with self.lock:
            q, ep = self.q.copy(), self.episode
        scale = width / 0.62
        img = np.full((height, width, 3), (185, 170, 150), np.uint8)

        def px(x: float, y: float) -> tuple[int, int]:  # x forward = up, y left = left
            return int(round(width / 2 - y * scale)), int(round(height - 6 - x * scale))

        for name in CLASSES:
            cx, cy = bin_center(name)
            cv2.circle(img, px(cx, cy), int(BIN_RADIUS * scale), (60, 90, 200), -1, cv2.LINE_AA)
        base = px(0.0, 0.0)
        cv2.circle(img, base, 6, (40, 40, 40), -1, cv2.LINE_AA)
        if ep is not None:
            half = int(BOX_HALF * scale * (1 + 2.5 * max(ep.box[2] - BOX_HALF, 0)))
            c = px(ep.box[0], ep.box[1])
            cv2.rectangle(img, (c[0] - half, c[1] - half), (c[0] + half, c[1] + half), (120, 80, 40), -1)
        tip = tip_position(q)
        elbow_r = L1 * math.sin(math.radians(q[1]))
        pan = math.radians(q[0])
        elbow = px(elbow_r * math.cos(pan), elbow_r * math.sin(pan))
        t = px(tip[0], tip[1])
        cv2.line(img, base, elbow, (230, 230, 230), 4, cv2.LINE_AA)
        cv2.line(img, elbow, t, (230, 230, 230), 3, cv2.LINE_AA)
        opening = 2 + int(q[5] / 100 * 6)
        cv2.circle(img, t, opening, (250, 120, 0), 2, cv2.LINE_AA)
        return img


_worlds: dict[str, World] = {}
_worlds_lock = threading.Lock()


def get_world(name: str = "default", seed: int = 0, sample_rate: float = DEFAULT_SAMPLE_RATE,
              box_spread: float = 1.0, stream: int = 0) -> World:
    """The named world, created on first use; later users must agree on its sensor rate."""
    with _worlds_lock:
        world = _worlds.get(name)
        if world is None:
            world = _worlds[name] = World(seed, sample_rate, box_spread, stream)
        elif world.sample_rate != float(sample_rate):
            raise ValueError(f"sim world {name!r} runs its sensor at {world.sample_rate:g} S/s; "
                             f"sample_rate={sample_rate:g} was asked for. Use the same sample_rate for the "
                             "robot and its tactile camera.")
        return world


def peek_world(name: str = "default") -> World | None:
    with _worlds_lock:
        return _worlds.get(name)


def drop_world(name: str = "default") -> None:
    with _worlds_lock:
        _worlds.pop(name, None)
