"""Does the tactile image hold the box's content when the arm chooses the bin? A probe of the sim world.

For the paper's four spectrogram conditions it runs expert episodes of the simulated shake-sort world
(the gym env's stepping: the world at 1 kHz physics, the expert at the control rate, the camera's own
FrameMaker), takes the tactile frame at the decision moment (the first observation of the carry to the
bin) and at offsets around it, and reports the accuracy of a cross-validated classifier that names the
content from that one frame (folds hold out whole episodes; 95 % Wilson intervals). The same for a
blank image, the top camera at the last frame before the decision and the joint history before it.

The classifier (scikit-learn): per frequency band (1 kHz wide up to 20 kHz, 10 kHz above), statistics of
the band's level over the image's time columns (mean, spread, upper quantiles, maximum), standardised,
multinomial logistic regression; 5-fold stratified CV.

Floors: both long windows >= 85 % at the decision frame; both short windows with the upper CI bound
<= 45 % at every offset from COMMIT_FRAMES before the decision up to it (the hold); blank, top camera and
joints before the decision <= 35 %. After the decision the carry heads for its bin, so the motion (and the
motor noise a short window hears) may show the bin: that is the robot's own action, which real motors
would show too, and the later offsets are printed without a floor. The last line prints the four
conditions' accuracies at the decision frame.

Run: .venv/bin/python benchmarks/bench_tactile_probe.py [--per-class 40] [--jobs 2]
"""

from __future__ import annotations

import argparse
import math
import pickle
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from scipy.stats import binomtest
from sklearn.linear_model import LogisticRegression
from sklearn.model_selection import StratifiedKFold, cross_val_predict
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler

from spectrobot_lerobot.config import SpectrobotCameraConfig
from spectrobot_lerobot.frames import FrameMaker
from spectrobot_lerobot.sim.expert import Plan, expert_action
from spectrobot_lerobot.sim.world import CLASSES, World
from spectrobot_lerobot.sim.world_source import SimWorldSourceConfig

FPS = 30
COMMIT_FRAMES = 10  # the hold's last third: where the recipe's policy replans before its carry (0.39 s)
OFFSETS = (-30, -20, -COMMIT_FRAMES, -5, 0, 10, 20, 30)  # frames around the decision frame
#: name -> (sample rate, n_fft, short window?)
CONDITIONS = {
    "20k_nfft512": (20_000, 512, False),
    "20k_nfft64": (20_000, 64, True),
    "200k_nfft4096": (200_000, 4096, False),
    "200k_nfft512": (200_000, 512, True),
}


def condition_camera(name: str) -> SpectrobotCameraConfig:
    rate, n_fft, _ = CONDITIONS[name]
    return SpectrobotCameraConfig(source=SimWorldSourceConfig(sample_rate=rate), n_fft=n_fft, f_max=rate / 2)


def run_episode(args: tuple[int, int, int, tuple[str, ...]]) -> dict:
    """One expert episode at one sample rate: the probed frames of every condition at that rate."""
    world_seed, index, rate, names = args
    makers = {n: FrameMaker(condition_camera(n), "g") for n in names}
    world = World(world_seed, rate, stream=index + 1)  # as the env: each episode its own sensor noise
    history = max(m.settings.seconds for m in makers.values())

    def advance(dt: float) -> None:
        first = world.synth.index
        samples = world.step(dt)
        for m in makers.values():
            m.push(samples, first)

    advance(history)  # idle at home before the box, as the env does
    ep = world.begin_episode(index)
    plan = Plan.draw(world_seed, index)
    decision = math.ceil(plan.decision * FPS - 1e-9)  # first observation at or after the carry's start
    wanted = {decision + o: o for o in OFFSETS}
    frames: dict[str, dict[int, np.ndarray]] = {n: {} for n in names}
    joints, top = [], None
    for step in range(decision + max(OFFSETS) + 1):
        if step in wanted:  # the observation of this step, before its action
            for n, m in makers.items():
                frames[n][wanted[step]] = m.image()[:, :, 0].copy()
        if step < decision:
            joints.append(world.joints())
        if step == decision - 1:
            top = world.render_top()
        world.set_targets(expert_action(ep, world.time, world_seed))
        advance(1.0 / FPS)
    return {"index": index, "content": ep.content, "frames": frames, "top": top,
            "joints": np.array(joints[-60:]), "success_path": ep.content}


def band_edges_hz(band_max: float) -> np.ndarray:
    """The probe's frequency bands: 1 kHz wide up to 20 kHz (where the gripper's low modes and the
    plastic's impacts are), 10 kHz wide above."""
    edges = list(np.arange(0.0, min(band_max, 20_000.0), 1_000.0)) + list(np.arange(20_000.0, band_max, 10_000.0))
    return np.array([*edges, band_max])


def band_features(images: np.ndarray, band_max: float) -> np.ndarray:
    """(n, h, w) grey images of a 0..band_max spectrogram -> per frequency band: the band's mean level over
    time, its spread, 75/90/98 % quantiles and maximum (how often and how loud it rang)."""
    n, h, _ = images.shape
    rows_hz = (h - 0.5 - np.arange(h)) / h * band_max  # row centre frequencies; row 0 is the top
    edges = band_edges_hz(band_max)
    bands = [images[:, (rows_hz >= a) & (rows_hz < b)] for a, b in zip(edges[:-1], edges[1:], strict=True)]
    rows = np.stack([band.mean(axis=1) for band in bands if band.shape[1]], axis=1)
    q = np.quantile(rows, [0.75, 0.9, 0.98], axis=2).transpose(1, 2, 0).reshape(n, -1)
    return np.concatenate([rows.mean(axis=2), rows.std(axis=2), q, rows.max(axis=2)], axis=1)


def probe(features: np.ndarray, labels: np.ndarray) -> float:
    """Cross-validated accuracy (5 folds, stratified; one sample per episode, so episodes are held out)."""
    if np.allclose(features, features[:1]):
        features = features + 0.0  # a constant input: the model can only learn the class prior
    model = make_pipeline(StandardScaler(), LogisticRegression(alpha=2.0, max_iter=2000))
    folds = StratifiedKFold(n_splits=5, shuffle=True, random_state=0)
    predicted = cross_val_predict(model, features, labels, cv=folds)
    return float(np.mean(predicted == labels))


def wilson(accuracy: float, n: int) -> tuple[float, float]:
    ci = binomtest(round(accuracy * n), n).proportion_ci(confidence_level=0.95, method="wilson")
    return float(ci.low), float(ci.high)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--per-class", type=int, default=40, help="episodes per box content (default 40)")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--world-seed", type=int, default=0)
    ap.add_argument("--conditions", nargs="+", default=list(CONDITIONS), choices=list(CONDITIONS))
    ap.add_argument("--cache", type=Path, default=None, metavar="DIR",
                    help="keep the generated frames here and reuse them on the next run")
    args = ap.parse_args()
    n_episodes = 4 * args.per_class  # every four consecutive episodes hold the four contents
    t0 = time.perf_counter()
    by_rate: dict[int, list[str]] = {}
    for name in args.conditions:
        by_rate.setdefault(CONDITIONS[name][0], []).append(name)
    results: dict[str, list[dict]] = {}
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        for rate, names in by_rate.items():
            cached = args.cache / f"probe_{rate}_{args.world_seed}_{n_episodes}.pkl" if args.cache else None
            if cached is not None and cached.is_file():
                results[str(rate)] = pickle.loads(cached.read_bytes())
                if all(n in results[str(rate)][0]["frames"] for n in names):
                    continue
            jobs = [(args.world_seed, i, rate, tuple(names)) for i in range(n_episodes)]
            results[str(rate)] = list(pool.map(run_episode, jobs, chunksize=4))
            print(f"generated {n_episodes} episodes at {rate / 1000:g} kS/s ({time.perf_counter() - t0:.0f} s)",
                  file=sys.stderr)
            if cached is not None:
                cached.parent.mkdir(parents=True, exist_ok=True)
                cached.write_bytes(pickle.dumps(results[str(rate)]))
    any_run = next(iter(results.values()))
    labels = np.array([CLASSES.index(r["content"]) for r in any_run])
    print(f"{n_episodes} expert episodes ({args.per_class} per class), world seed {args.world_seed}; accuracy of a "
          f"5-fold cross-validated classifier [95 % Wilson CI], chance 25 %; offsets in frames at {FPS} fps "
          f"(commit horizon {COMMIT_FRAMES} frames)")
    header = "condition        window  " + "".join(f"{o:>+16d}" for o in OFFSETS)
    print(header)
    at_decision: dict[str, float] = {}
    failures: list[str] = []
    for name in args.conditions:
        rate, n_fft, short = CONDITIONS[name]
        runs = results[str(rate)]
        seconds = condition_camera(name).spectrogram_settings().seconds
        cells = []
        for o in OFFSETS:
            images = np.stack([r["frames"][name][o] for r in runs]).astype(np.float32)
            acc = probe(band_features(images, rate / 2), labels)
            lo, hi = wilson(acc, n_episodes)
            cells.append(f"{100 * acc:5.1f} [{100 * lo:2.0f},{100 * hi:3.0f}]")
            if o == 0:
                at_decision[name] = acc
            if short and -COMMIT_FRAMES <= o <= 0 and hi > 0.45:
                failures.append(f"{name} at {o:+d} frames: upper CI {100 * hi:.1f} % > 45 %")
            if not short and o == 0 and acc < 0.85:
                failures.append(f"{name} at the decision frame: {100 * acc:.1f} % < 85 %")
        print(f"{name:<16} {seconds:5.2f} s " + "".join(f"{c:>16}" for c in cells))
    blank = probe(np.zeros((n_episodes, 4)), labels)
    top = probe(np.stack([r["top"][::4, ::4].reshape(-1) for r in any_run]).astype(np.float32), labels)
    joints = probe(np.stack([r["joints"][::3].reshape(-1) for r in any_run]), labels)
    for name, acc in (("blank image", blank), ("top camera (decision - 1 frame)", top),
                      ("joints (2 s before the decision)", joints)):
        lo, hi = wilson(acc, n_episodes)
        print(f"{name:<34} {100 * acc:5.1f} % [{100 * lo:.0f}, {100 * hi:.0f}]")
        if acc > 0.35:
            failures.append(f"{name}: {100 * acc:.1f} % > 35 %")
    print(f"({time.perf_counter() - t0:.0f} s)")
    for f in failures:
        print(f"FLOOR NOT MET: {f}")
    print("accuracy at the decision frame: " + ", ".join(f"{n} {100 * a:.1f} %" for n, a in at_decision.items()))
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
