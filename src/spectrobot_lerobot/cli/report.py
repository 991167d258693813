"""spectrobot-report: success rates with 95 % Wilson intervals and confusion matrices, as in the paper.

Input: `spectrobot_episodes.jsonl` label files (see `spectrobot_lerobot.episodes`), given directly or as
folders holding them (a `lerobot-eval --output_dir`, a rollout dataset root). Episodes are grouped by their
`condition` (default: the label file's folder name). Success rates count every episode; one that never
reached a bin (`chosen: null`) is a failure, counted apart as "not delivered" when the box was lifted
and as a grasp failure when it never left the table. Confusion matrices count delivered episodes only.
Where labels give the held box's peak acceleration (`peak_g`), the share of episodes shaken to >= 1.5 g
is reported too (whether the policy shook the box at all). Where an `eval_info.json` sits next to a label
file, its success count is cross-checked against the labels.

    spectrobot-report --paths="[outputs/eval]" --out=outputs/report
"""

from __future__ import annotations

import json
import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import binomtest

from ..episodes import CONTENT_CLASSES, EpisodeLabel, find_episode_files, read_episodes
from . import figures
from .common import CliError, parse_config, run_tool

PROG = "spectrobot-report"
EVAL_INFO = "eval_info.json"
CHANCE = 1.0 / len(CONTENT_CLASSES)
SHAKEN_G = 1.5  # a box shaken at least this hard (peak vertical acceleration, g) rattled its contents


# ---- numbers -----------------------------------------------------------------------------------
def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float] | None:
    """The Wilson score interval of successes/n (scipy's), None for n = 0."""
    if n == 0:
        return None
    ci = binomtest(successes, n).proportion_ci(confidence_level=confidence, method="wilson")
    return float(ci.low), float(ci.high)


def _rate(successes: int, n: int, confidence: float) -> dict[str, Any]:
    ci = wilson_interval(successes, n, confidence)
    return {"episodes": n, "successes": successes, "success_rate": successes / n if n else None,
            "ci_low": ci[0] if ci else None, "ci_high": ci[1] if ci else None}


def _fates(eps: list[EpisodeLabel]) -> dict[str, Any]:
    """How the undelivered episodes ended, and how many were shaken (None where labels do not say)."""
    measured = [e for e in eps if e.peak_g is not None]
    return {"not_delivered": sum(e.fate == "not delivered" for e in eps),
            "grasp_failures": sum(e.fate == "grasp failure" for e in eps),
            "shaken": sum(e.peak_g >= SHAKEN_G for e in measured) if measured else None,  # type: ignore[operator]
            "shaken_of": len(measured) if measured else None}


def summarise(labels: list[EpisodeLabel], confidence: float = 0.95) -> list[dict[str, Any]]:
    """One summary per condition, in the order conditions first appear."""
    groups: dict[str, list[EpisodeLabel]] = {}
    for label in labels:
        groups.setdefault(label.condition or "", []).append(label)
    out = []
    for condition, eps in groups.items():
        counts = np.zeros((len(CONTENT_CLASSES), len(CONTENT_CLASSES)), dtype=int)
        for e in eps:
            if e.delivered:
                counts[CONTENT_CLASSES.index(e.true), CONTENT_CLASSES.index(e.chosen)] += 1
        per_class = {}
        for c in CONTENT_CLASSES:
            mine = [e for e in eps if e.true == c]
            per_class[c] = {**_rate(sum(e.success for e in mine), len(mine), confidence), **_fates(mine)}
        out.append({
            "condition": condition,
            **_rate(sum(e.success for e in eps), len(eps), confidence),
            **_fates(eps),
            "delivered": sum(e.delivered for e in eps),
            "per_class": per_class,
            "confusion": {"rows": "true content", "columns": "chosen bin", "classes": list(CONTENT_CLASSES),
                          "counts": counts.tolist()},
        })
    return out


def eval_info_successes(info: dict[str, Any]) -> dict[int, bool] | None:
    """Success per episode number in a lerobot-eval `eval_info.json` (0.6: per_task metrics, in episode
    order; older: per_episode with episode_ix)."""
    if isinstance(info.get("per_episode"), list):
        return {int(ep.get("episode_ix", i)): bool(ep.get("success")) for i, ep in enumerate(info["per_episode"])}
    if isinstance(info.get("per_task"), list):
        flat = [bool(s) for task in info["per_task"] for s in task.get("metrics", {}).get("successes", [])]
        return dict(enumerate(flat))
    return None


def _numbers(episodes: list[int]) -> str:
    return ", ".join(map(str, episodes[:12])) + (f" and {len(episodes) - 12} more" if len(episodes) > 12 else "")


def cross_check(file: Path, labels: list[EpisodeLabel]) -> dict[str, Any] | None:
    """Compare a label file with the eval_info.json beside it, episode by episode, if there is one."""
    path = file.parent / EVAL_INFO
    if not path.is_file():
        return None
    try:
        successes = eval_info_successes(json.loads(path.read_text()))
    except (ValueError, AttributeError, TypeError) as exc:
        return {"eval_info": str(path), "agrees": False, "problem": f"unreadable: {exc}"}
    if successes is None:
        return {"eval_info": str(path), "agrees": False, "problem": "no per-episode successes in it"}
    # eval_info numbers its episodes 0, 1, ... in reset-seed order (seeds --seed, --seed + 1, ...); labels with
    # seeds are matched on those, so an env numbering its episodes otherwise (--env.seed_base) still lines up
    seeds = [e.seed for e in labels]
    if labels and None not in seeds:
        first = min(seeds)  # type: ignore[type-var]
        by_episode = {e.seed - first: e for e in labels}  # type: ignore[operator]
    else:
        by_episode = {e.episode: e for e in labels}
    missing = sorted(set(successes) - set(by_episode))
    extra = sorted(set(by_episode) - set(successes))
    disagree = sorted(i for i in set(successes) & set(by_episode) if successes[i] != by_episode[i].success)
    check = {"eval_info": str(path), "labels": str(file), "eval_episodes": len(successes),
             "eval_successes": sum(successes.values()), "label_episodes": len(labels),
             "label_successes": sum(e.success for e in labels), "missing_labels": missing, "extra_labels": extra,
             "disagreeing_episodes": disagree}
    check["agrees"] = not (missing or extra or disagree)
    problems = []
    if missing:
        problems.append(f"no label for eval episode(s) {_numbers(missing)}")
    if extra:
        problems.append(f"labels for episode(s) {_numbers(extra)} that eval_info.json does not have")
    if disagree:
        problems.append(f"success differs in episode(s) {_numbers(disagree)}")
    if problems:
        check["problem"] = "; ".join(problems) + (f" ({check['label_successes']}/{check['label_episodes']} "
                                                  f"successes in the labels, {check['eval_successes']}/"
                                                  f"{check['eval_episodes']} in eval_info.json)")
    return check


def build_report(paths: list[str], confidence: float = 0.95) -> dict[str, Any]:
    files = find_episode_files(paths)
    labels: list[EpisodeLabel] = []
    checks, warnings = [], []
    for file in files:
        mine = read_episodes([file])
        labels += mine
        dup = [ep for ep, n in Counter((e.condition, e.episode) for e in mine).items() if n > 1]
        if dup:
            warnings.append(f"{file}: episode numbers repeated within one condition: {sorted(d[1] for d in dup)}")
        check = cross_check(file, mine)
        if check is not None:
            checks.append(check)
            if not check["agrees"]:
                warnings.append(f"{file}: labels disagree with {check['eval_info']}: {check['problem']}")
    if not labels:
        raise CliError(f"no episodes in {', '.join(map(str, files))}")
    return {"confidence": confidence, "interval": "Wilson score (scipy.stats.binomtest.proportion_ci)",
            "classes": list(CONTENT_CLASSES), "sources": [str(f) for f in files],
            "conditions": summarise(labels, confidence), "eval_info_checks": checks, "warnings": warnings}


# ---- text --------------------------------------------------------------------------------------
NAMES = {"empty": "empty", "1_spacer": "1 plastic spacer", "7_spacers": "7 plastic spacers",
         "7_nuts": "7 metallic nuts"}


def _pct(x: float | None) -> str:
    return "    -  " if x is None else f"{100 * x:5.1f} %"


def _shaken(c: dict[str, Any]) -> str:
    return "-" if c["shaken_of"] is None else f"{c['shaken']}/{c['shaken_of']}"


def format_report(report: dict[str, Any]) -> str:
    level = round(100 * report["confidence"])
    width = max(17, *(len(c["condition"]) for c in report["conditions"]))
    lines = [f"{'condition':<{width}}  episodes  successes     rate   {level} % Wilson CI      not delivered"
             f"  grasp failures  shaken >= {SHAKEN_G:g} g"]
    for c in report["conditions"]:
        lines.append(f"{c['condition']:<{width}}  {c['episodes']:8d}  {c['successes']:9d}  {_pct(c['success_rate'])}"
                     f"  [{_pct(c['ci_low'])}, {_pct(c['ci_high'])}]  {c['not_delivered']:13d}"
                     f"  {c['grasp_failures']:14d}  {_shaken(c):>14}")
    for c in report["conditions"]:
        lines += ["", f"{c['condition']}: success per box content (undelivered boxes count as failures)"]
        for k in CONTENT_CLASSES:
            p = c["per_class"][k]
            lines.append(f"  {NAMES[k]:<{width}}  {p['successes']:3d}/{p['episodes']:<3d} {_pct(p['success_rate'])}  "
                         f"[{_pct(p['ci_low'])}, {_pct(p['ci_high'])}]  not delivered {p['not_delivered']}, "
                         f"grasp failures {p['grasp_failures']}")
        lines += [f"{c['condition']}: confusion over {c['delivered']} delivered episodes "
                  "(rows: true content, columns: chosen bin)",
                  " " * 19 + "".join(f"{NAMES[k]:>19}" for k in CONTENT_CLASSES)]
        for k, row in zip(CONTENT_CLASSES, c["confusion"]["counts"], strict=True):
            lines.append(f"{NAMES[k]:>19}" + "".join(f"{v:19d}" for v in row))
    lines += [f"warning: {w}" for w in report["warnings"]]
    return "\n".join(lines)


# ---- the figure ----------------------------------------------------------------------------------
def draw_report(report: dict[str, Any], path: Path) -> list[dict[str, Any]]:
    """Write the figure: success rates per condition (all episodes, undelivered ones as failures) with Wilson
    whiskers and the chance line, per-class rates, and one confusion matrix per condition (delivered
    episodes). Returns the bars drawn (condition, rate, interval) for checks."""
    conds = report["conditions"]
    n = len(conds)
    cols = min(n, 4)
    rows = math.ceil(n / cols)
    fig = figures.figure(max(7.0, 3.2 * cols), 4.2 + 3.2 * rows)
    grid = fig.add_gridspec(1 + rows, cols, height_ratios=[1.4] + [1.0] * rows)
    ax = fig.add_subplot(grid[0, :])
    level = round(100 * report["confidence"])
    x = np.arange(n)
    width = 0.8 / (1 + len(CONTENT_CLASSES))
    bars = []
    for i, c in enumerate(conds):
        if c["success_rate"] is None:
            continue
        rate, lo, hi = c["success_rate"], c["ci_low"], c["ci_high"]
        ax.bar(i - 0.4 + width / 2, rate, width, color="tab:blue", label="all episodes" if i == 0 else None)
        ax.errorbar(i - 0.4 + width / 2, rate, yerr=[[rate - lo], [hi - rate]], color="black", capsize=4)
        ax.text(i - 0.4 + width / 2, hi + 0.02, f"{100 * rate:.1f} %", ha="center", va="bottom", fontsize=8)
        bars.append({"condition": c["condition"], "rate": rate, "ci": [lo, hi]})
        for j, k in enumerate(CONTENT_CLASSES):
            p = c["per_class"][k]
            if p["success_rate"] is None:
                continue
            ax.bar(i - 0.4 + width * (j + 1.5), p["success_rate"], width, color=f"C{j + 1}", alpha=0.8,
                   label=NAMES[k] if i == 0 else None)
    ax.axhline(CHANCE, color="tab:red", linestyle="--", linewidth=1, label="chance (25 %)")
    ax.set_xticks(x, [f"{c['condition']}\n{c['successes']}/{c['episodes']}" for c in conds])
    ax.set_ylim(0, 1.35)
    ax.set_yticks(np.linspace(0, 1, 6))
    ax.yaxis.set_major_formatter(figures.FuncFormatter(lambda v, _: f"{100 * v:.0f} %"))
    ax.set_ylabel("success rate")
    ax.set_title(f"Success rate, {level} % Wilson intervals; undelivered boxes count as failures", fontsize=9)
    ax.legend(fontsize=7, ncol=3, loc="upper center")
    for i, c in enumerate(conds):
        m = fig.add_subplot(grid[1 + i // cols, i % cols])
        counts = np.array(c["confusion"]["counts"])
        totals = counts.sum(axis=1, keepdims=True)
        share = np.divide(counts, totals, out=np.zeros(counts.shape, float), where=totals > 0)
        m.imshow(share, cmap="Blues", vmin=0, vmax=1)
        for r in range(counts.shape[0]):
            for k in range(counts.shape[1]):
                m.text(k, r, str(counts[r, k]), ha="center", va="center", fontsize=8,
                       color="white" if share[r, k] > 0.5 else "black")
        m.set_xticks(range(len(CONTENT_CLASSES)), [NAMES[k].replace(" ", "\n") for k in CONTENT_CLASSES], fontsize=7)
        m.set_yticks(range(len(CONTENT_CLASSES)), [NAMES[k] for k in CONTENT_CLASSES], fontsize=7)
        m.set_xlabel("chosen bin", fontsize=8)
        m.set_ylabel("true content", fontsize=8)
        m.set_title(f"{c['condition']} ({c['delivered']} delivered)", fontsize=8)
    figures.save(fig, path)
    return bars


# ---- the tool --------------------------------------------------------------------------------------
@dataclass
class ReportConfig:
    """Success rates with Wilson score intervals and confusion matrices from spectrobot_episodes.jsonl files."""

    # label files, or folders searched recursively (lerobot-eval output dirs, rollout datasets), e.g. "[a, b]"
    paths: list[str] = field(default_factory=list)
    out: Path = Path(".")  # where report.json and report.png go
    confidence: float = 0.95  # the intervals' confidence level, in (0, 1)


def legacy_argv(argv: list[str]) -> list[str]:
    """The old argparse form `PATH... [--out DIR] [--confidence X]` (shipped scripts before 0.2) as
    draccus arguments; the `--field=value` form passes through unchanged."""
    paths, kept, i = [], [], 0
    while i < len(argv):
        arg = argv[i]
        if arg in ("--out", "--confidence") and i + 1 < len(argv):
            kept.append(f"{arg}={argv[i + 1]}")
            i += 2
            continue
        (kept if arg.startswith("-") else paths).append(arg)
        i += 1
    return kept + ([f"--paths=[{', '.join(paths)}]"] if paths else [])


def main(argv: list[str] | None = None) -> None:
    import sys

    def body() -> int:
        args = parse_config(ReportConfig, legacy_argv(list(sys.argv[1:] if argv is None else argv)))
        if not args.paths:
            raise CliError("paths is required: --paths=\"[DIR, ...]\" (label files or folders holding them)")
        if isinstance(args.confidence, bool) or not 0 < args.confidence < 1:
            raise CliError(f"confidence={args.confidence!r} is invalid: it must be between 0 and 1")
        try:
            report = build_report([str(p) for p in args.paths], args.confidence)
        except (FileNotFoundError, ValueError) as exc:
            raise CliError(str(exc)) from None
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        bars = draw_report(report, out / "report.png")
        report["plot"] = {"file": str(out / "report.png"), "bars": bars}
        (out / "report.json").write_text(json.dumps(report, indent=2) + "\n")
        print(format_report(report))
        print(f"\nwrote {out / 'report.json'} and {out / 'report.png'}")
        return 0

    run_tool(PROG, body)
