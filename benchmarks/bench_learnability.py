"""The learnability ladder of a finished `examples/cpu_recipe.sh` run: each rung, its floor and its cost.

- (a) Motion: of the held-out eval episodes with the tactile image, the share whose box the policy shook to
  >= 1.5 g (the labels' `peak_g`: the held box's largest vertical acceleration). Floor 90 %.
- (b) Decision: `examples/decision_probe.py`, open loop on the training episodes: the planned bin is the
  content's own, all four bins, with touch; and near chance blanked.
- (c) The whole task: success with touch (floor: the Wilson 95 % lower bound above chance, 25 %), and the
  same policy with the tactile image blanked (near chance).
Costs come from the recipe's stage lines (`spectrobot: HH:MM:SS <stage>`) in its log, when given.

Run: .venv/bin/python benchmarks/bench_learnability.py outputs/cpu_recipe [--log recipe.log] [--episodes 40]
Exits 1 when a floor is not met.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from datetime import datetime, timedelta
from pathlib import Path

from scipy.stats import binomtest

from spectrobot_lerobot.episodes import read_episodes

SHAKEN_G = 1.5
MOTION_FLOOR = 0.9
CHANCE = 0.25


def wilson(k: int, n: int) -> tuple[float, float]:
    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    return float(ci.low), float(ci.high)


def stage_costs(log: Path) -> dict[str, float]:
    """Seconds from each recipe stage line to the next (the last one to the log's last stage line)."""
    stamps = [(m.group(2).split(":")[0], datetime.strptime(m.group(1), "%H:%M:%S"))
              for m in re.finditer(r"^spectrobot: (\d\d:\d\d:\d\d) (.+)$", log.read_text(errors="replace"), re.M)]
    costs: dict[str, float] = {}
    for (name, start), (_, end) in zip(stamps, stamps[1:], strict=False):
        costs[name] = costs.get(name, 0.0) + ((end - start) % timedelta(days=1)).total_seconds()
    return costs


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("work", type=Path, help="the recipe's WORKDIR")
    ap.add_argument("--log", type=Path, default=None, help="the recipe's output, for the stage costs")
    ap.add_argument("--episodes", type=int, default=40, help="training episodes for the decision probe")
    args = ap.parse_args()
    failures: list[str] = []
    costs = stage_costs(args.log) if args.log else {}

    def cost(*names: str) -> str:
        found = [costs[n] for n in names if n in costs]
        return f"{sum(found) / 60:.1f} min" if found else "-"

    tactile = read_episodes([args.work / "eval" / "tactile"])
    measured = [e for e in tactile if e.peak_g is not None]
    shaken = sum(e.peak_g >= SHAKEN_G for e in measured)  # type: ignore[operator]
    share = shaken / len(measured) if measured else 0.0
    print(f"(a) motion: {shaken}/{len(measured)} held-out episodes shaken to >= {SHAKEN_G} g ({100 * share:.1f} %, "
          f"floor {100 * MOTION_FLOOR:.0f} %); cost: dataset {cost('dataset')}, training {cost('train')}")
    if share < MOTION_FLOOR:
        failures.append(f"(a) {100 * share:.1f} % < {100 * MOTION_FLOOR:.0f} %")

    policy = args.work / "train" / "checkpoints" / "last" / "pretrained_model"
    probe_json = args.work / "decision_probe.json"
    probe = subprocess.run([sys.executable, str(Path(__file__).parents[1] / "examples" / "decision_probe.py"),
                            str(policy), str(args.work / "dataset"), "--episodes", str(args.episodes),
                            "--json", str(probe_json)], capture_output=True, text=True)
    if probe.returncode != 0:
        print(probe.stderr[-2000:], file=sys.stderr)
        return 1
    rows = json.loads(probe_json.read_text())
    right = sum(r["tactile_bin"] == r["true"] for r in rows)
    blank = sum(r["blanked_bin"] == r["true"] for r in rows)
    per_bin = {c: sum(r["tactile_bin"] == c == r["true"] for r in rows) for c in dict.fromkeys(r["true"] for r in rows)}
    lo, _ = wilson(right, len(rows))
    print(f"(b) decision, open loop: planned bin right {right}/{len(rows)} with touch (per bin {per_bin}), "
          f"{blank}/{len(rows)} blanked")
    if lo <= CHANCE or not all(per_bin.values()):
        failures.append(f"(b) {right}/{len(rows)} with touch, per bin {per_bin}")

    report = json.loads((args.work / "report" / "report.json").read_text())
    for c in report["conditions"]:
        k, n = c["successes"], c["episodes"]
        lo, hi = c["ci_low"], c["ci_high"]
        print(f"(c) whole task, {c['condition']}: {k}/{n} = {100 * k / n:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}] "
              f"(not delivered {c['not_delivered']}, grasp failures {c['grasp_failures']}); eval cost "
              f"{cost('eval ' + c['condition'])}")
        if c["condition"] == "tactile" and lo <= CHANCE:
            failures.append(f"(c) tactile: Wilson lower bound {100 * lo:.1f} % <= 25 %")
    for f in failures:
        print(f"FLOOR NOT MET: {f}")
    return 1 if failures else 0


if __name__ == "__main__":
    raise SystemExit(main())
