"""The simulated shake-sort world: an SO-101-like arm, an opaque box with hidden contents, four bins.

The world advances in fixed physics steps (1 ms). Two drivers exist: `step(dt)` for the gym env (no
wall clock) and `sync()` for the real-time robot, which catches the world up to the wall clock; both hand
the tactile samples they produced to the world's listeners (the `sim_world` source), so the robot's
tactile camera is an ordinary spectrobot camera.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import cv2
import numpy as np

from .vibration import CONTENTS, Rattle, SensorSynth

JOINTS = ("shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll", "gripper")
CLASSES = tuple(CONTENTS)  # ("empty", "1_spacer", "7_spacers", "7_nuts")
L1, L2, L3, SHOULDER_Z = 0.116, 0.135, 0.10, 0.10  # link lengths and shoulder height, m
BIN_PAN_DEG = {"empty": 70.0, "1_spacer": 38.0, "7_spacers": -38.0, "7_nuts": -70.0}
BIN_R, BIN_RADIUS = 0.21, 0.055
BOX_HALF = 0.025
PHYSICS_DT = 1e-3
SERVO_HZ = 10.0  # position servo bandwidth
SERVO_ZETA = 0.9
MAX_SPEED = 240.0  # deg/s
GRASP_DISTANCE = 0.035
GRASP_CLOSED = 25.0  # gripper below this holds the box
RELEASE_OPEN = 45.0


def tip_position(q: np.ndarray) -> np.ndarray:
    """Gripper tip (x, y, z) in m for joint angles q (deg): pan, then three links in a vertical plane."""
    pan, a1, a2, a3 = np.radians(q[:4])
    r = L1 * math.sin(a1) + L2 * math.sin(a1 + a2) + L3 * math.sin(a1 + a2 + a3)
    z = SHOULDER_Z + L1 * math.cos(a1) + L2 * math.cos(a1 + a2) + L3 * math.cos(a1 + a2 + a3)
    return np.array([r * math.cos(pan), r * math.sin(pan), z])


def reach(x: float, y: float, z: float, pitch_deg: float = 180.0) -> np.ndarray:
    """Joint angles (first four) putting the tip at (x, y, z), gripper pitched `pitch_deg` from vertical."""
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


HOME_TIP = (0.17, 0.0, SHOULDER_Z + 0.08)  # m: the rest pose, gripper open
HOME = np.array([*reach(*HOME_TIP), 0.0, 80.0])  # degrees; gripper 0 (closed) .. 100 (open)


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
    rattle: Rattle | None = field(default=None, repr=False)

    @property
    def success(self) -> bool:
        return self.delivered == self.content


class World:
    """Thread-safe: the robot, the expert, the tactile source and the env may use it from any thread."""

    def __init__(self, seed: int = 0, sample_rate: float = 20_000.0) -> None:
        self.seed = int(seed)
        self.sample_rate = float(sample_rate)
        self.lock = threading.RLock()
        self.q = HOME.copy()
        self.qd = np.zeros(len(JOINTS))
        self.target = HOME.copy()
        self.time = 0.0
        self.episode: Episode | None = None
        self.episodes_begun = 0
        self.synth = SensorSynth(self.sample_rate, self.seed, len(JOINTS))
        self._listeners: list[Callable[[np.ndarray, int, float], None]] = []
        self._wall0: float | None = None
        self._tip_v = 0.0  # vertical tip speed, for the box's acceleration
        self._pending_impacts: list = []

    # ---- episodes -------------------------------------------------------------------------------
    def content_of(self, index: int) -> str:
        """Contents cycle through all four classes in a seeded order, every four episodes."""
        block = np.random.default_rng([self.seed, index // 4, 11]).permutation(len(CLASSES))
        return CLASSES[int(block[index % 4])]

    def begin_episode(self, index: int | None = None) -> Episode:
        """A new box at a randomised pose on the table; the arm stays where it is (the expert homes it)."""
        with self.lock:
            index = self.episodes_begun if index is None else int(index)
            rng = np.random.default_rng([self.seed, index, 23])
            pan = math.radians(rng.uniform(-12, 12))
            r = rng.uniform(0.20, 0.245)
            box = np.array([r * math.cos(pan), r * math.sin(pan), BOX_HALF])
            content = self.content_of(index)
            self.episode = Episode(index, content, box, self.time, box.copy(), rattle=Rattle(content, rng))
            self.episodes_begun = max(self.episodes_begun, index + 1)
            return self.episode

    def reset_arm(self) -> None:
        with self.lock:
            self.q, self.qd, self.target = HOME.copy(), np.zeros(len(JOINTS)), HOME.copy()

    # ---- commands and state -----------------------------------------------------------------
    def set_targets(self, target: np.ndarray) -> None:
        with self.lock:
            self.target = np.clip(np.asarray(target, dtype=np.float64), -180.0, 180.0)
            self.target[5] = np.clip(self.target[5], 0.0, 100.0)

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
        acc = w * w * (self.target - self.q) - 2 * SERVO_ZETA * w * self.qd
        self.qd = np.clip(self.qd + acc * dt, -MAX_SPEED, MAX_SPEED)
        z_before = tip_position(self.q)[2]
        self.q = self.q + self.qd * dt
        tip = tip_position(self.q)
        v = (tip[2] - z_before) / dt
        box_accel = (v - self._tip_v) / dt
        self._tip_v = v
        self.time += dt
        ep = self.episode
        if ep is None:
            return []
        gripper = self.q[5]
        if not ep.held and not ep.released and gripper < GRASP_CLOSED and np.linalg.norm(tip - ep.box) < GRASP_DISTANCE:
            ep.held = True
        if ep.held:
            ep.box = tip.copy()
            ep.lifted |= tip[2] > BOX_HALF + 0.03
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


def get_world(name: str = "default", seed: int = 0, sample_rate: float = 20_000.0) -> World:
    """The named world, created on first use; later users must agree on its sensor rate."""
    with _worlds_lock:
        world = _worlds.get(name)
        if world is None:
            world = _worlds[name] = World(seed, sample_rate)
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
