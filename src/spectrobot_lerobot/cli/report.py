"""spectrobot-report: success rates with 95 % Wilson intervals and confusion matrices, as in the paper.

Input: `spectrobot_episodes.jsonl` label files (see `spectrobot_lerobot.episodes`), given directly or as
folders holding them (a `lerobot-eval --output_dir`, a rollout dataset root). Episodes are grouped by their
`condition` (default: the label file's folder name). Success rates count every episode, grasp failures
(`chosen: null`) as failures; confusion matrices count delivered episodes only. Where an `eval_info.json`
sits next to a label file, its success count is cross-checked against the labels.
"""

from __future__ import annotations

import argparse
import json
import math
from collections import Counter
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from scipy.stats import binomtest

from ..episodes import CONTENT_CLASSES, EpisodeLabel, find_episode_files, read_episodes
from . import plot
from .common import CliError, run_tool

PROG = "spectrobot-report"
EVAL_INFO = "eval_info.json"
SHORT = {"empty": "empty", "1_spacer": "1 sp", "7_spacers": "7 sp", "7_nuts": "7 nuts"}
CHANCE = 1.0 / len(CONTENT_CLASSES)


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
            per_class[c] = {**_rate(sum(e.success for e in mine), len(mine), confidence),
                            "grasp_failures": sum(not e.delivered for e in mine)}
        out.append({
            "condition": condition,
            **_rate(sum(e.success for e in eps), len(eps), confidence),
            "grasp_failures": sum(not e.delivered for e in eps),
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
def _pct(x: float | None) -> str:
    return "   -  " if x is None else f"{100 * x:5.1f}%"


def format_report(report: dict[str, Any]) -> str:
    level = round(100 * report["confidence"])
    width = max(12, *(len(c["condition"]) for c in report["conditions"]))
    lines = [f"{'condition':<{width}}  episodes  successes   rate   {level}% Wilson CI     grasp failures"]
    for c in report["conditions"]:
        lines.append(f"{c['condition']:<{width}}  {c['episodes']:8d}  {c['successes']:9d}  {_pct(c['success_rate'])}"
                     f"  [{_pct(c['ci_low'])}, {_pct(c['ci_high'])}]  {c['grasp_failures']:14d}")
    for c in report["conditions"]:
        lines += ["", f"{c['condition']}: confusion over {c['delivered']} delivered episodes "
                      "(rows: true content, columns: chosen bin)",
                  " " * 11 + "".join(f"{k:>10}" for k in CONTENT_CLASSES)]
        for k, row in zip(CONTENT_CLASSES, c["confusion"]["counts"], strict=True):
            lines.append(f"{k:>11}" + "".join(f"{v:10d}" for v in row))
    lines += [f"warning: {w}" for w in report["warnings"]]
    return "\n".join(lines)


# ---- the figure ----------------------------------------------------------------------------------
BAR_TOP, BAR_BASE, BAR_LEFT = 60, 320, 70
BAR_COLOR = (200, 140, 60)  # BGR
MATRIX_CELL, MATRIX_BLOCK = 40, 260


def draw_report(report: dict[str, Any]) -> tuple[np.ndarray, list[dict[str, Any]]]:
    """(BGR image, bar geometry): success-rate bars with Wilson whiskers over confusion matrices."""
    conds = report["conditions"]
    width = max(720, BAR_LEFT + 30 + 120 * len(conds), 40 + MATRIX_BLOCK * min(len(conds), 4))
    per_row = max(1, (width - 40) // MATRIX_BLOCK)
    rows = math.ceil(len(conds) / per_row)
    height = BAR_BASE + 60 + rows * MATRIX_BLOCK + 10
    img = plot.canvas(width, height)
    level = round(100 * report["confidence"])
    plot.text(img, f"Success rate (all episodes, grasp failures as failures) with {level}% Wilson intervals",
              BAR_LEFT, 24, 0.5)
    right = width - 30
    span = BAR_BASE - BAR_TOP

    def y_of(p: float) -> int:
        return round(BAR_BASE - p * span)

    for t in (0.0, 0.2, 0.4, 0.6, 0.8, 1.0):
        cv2.line(img, (BAR_LEFT, y_of(t)), (right, y_of(t)), plot.GRID, 1)
        plot.text(img, f"{100 * t:.0f}%", BAR_LEFT - 8, y_of(t), align="right", valign="center")
    slot = (right - BAR_LEFT) / max(len(conds), 1)
    bars = []
    for i, c in enumerate(conds):
        cx = round(BAR_LEFT + (i + 0.5) * slot)
        half = round(min(40, slot * 0.3))
        if c["success_rate"] is not None:
            top = y_of(c["success_rate"])
            cv2.rectangle(img, (cx - half, top), (cx + half, BAR_BASE), BAR_COLOR, cv2.FILLED)
            lo, hi = y_of(c["ci_low"]), y_of(c["ci_high"])
            cv2.line(img, (cx, lo), (cx, hi), plot.INK, 2)
            for y in (lo, hi):
                cv2.line(img, (cx - 8, y), (cx + 8, y), plot.INK, 2)
            plot.text(img, f"{100 * c['success_rate']:.0f}%", cx + half + 4, top, 0.4, valign="top")
            bars.append({"condition": c["condition"], "x": cx, "half_width": half, "top": top, "base": BAR_BASE,
                         "ci_top": hi, "ci_bottom": lo})
        name = c["condition"]
        while plot.text_width(name) > slot - 6 and len(name) > 4:
            name = name[:-2] + "~"
        plot.text(img, name, cx, BAR_BASE + 18, align="center")
        plot.text(img, f"{c['successes']}/{c['episodes']}", cx, BAR_BASE + 34, 0.35, align="center")
    plot.dashed_hline(img, BAR_LEFT, right, y_of(CHANCE), plot.ACCENT)
    plot.text(img, "chance", right, y_of(CHANCE) - 4, 0.35, plot.ACCENT, align="right")
    cv2.line(img, (BAR_LEFT, BAR_BASE), (right, BAR_BASE), plot.INK, 1)
    for i, c in enumerate(conds):
        x0 = 20 + (i % per_row) * MATRIX_BLOCK
        y0 = BAR_BASE + 60 + (i // per_row) * MATRIX_BLOCK
        _draw_matrix(img, c, x0, y0)
    return img, bars


def _draw_matrix(img: np.ndarray, c: dict[str, Any], x0: int, y0: int) -> None:
    counts = np.array(c["confusion"]["counts"])
    n = len(CONTENT_CLASSES)
    left, top = x0 + 55, y0 + 30
    plot.text(img, f"{c['condition']} ({c['delivered']} delivered)", x0, y0 + 12, 0.42)
    for r in range(n):
        total = counts[r].sum()
        plot.text(img, SHORT[CONTENT_CLASSES[r]], left - 5, top + (r + 0.5) * MATRIX_CELL, 0.35,
                  align="right", valign="center")
        for k in range(n):
            share = counts[r, k] / total if total else 0.0
            shade = round(255 - 200 * share)
            p0 = (left + k * MATRIX_CELL, top + r * MATRIX_CELL)
            p1 = (p0[0] + MATRIX_CELL - 1, p0[1] + MATRIX_CELL - 1)
            cv2.rectangle(img, p0, p1, (shade, shade, shade), cv2.FILLED)
            cv2.rectangle(img, p0, p1, plot.GRID, 1)
            plot.text(img, str(counts[r, k]), p0[0] + MATRIX_CELL / 2, p0[1] + MATRIX_CELL / 2, 0.4,
                      (255, 255, 255) if share > 0.5 else plot.INK, align="center", valign="center")
    for k in range(n):
        plot.text(img, SHORT[CONTENT_CLASSES[k]], left + (k + 0.5) * MATRIX_CELL, top + n * MATRIX_CELL + 14,
                  0.33, align="center")
    plot.text(img, "rows: true   columns: chosen bin", left, top + n * MATRIX_CELL + 32, 0.33)


# ---- the tool --------------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROG, description="Success rates with Wilson score intervals and confusion matrices from "
        "spectrobot_episodes.jsonl files (or folders holding them: lerobot-eval output dirs, rollout datasets).")
    parser.add_argument("paths", nargs="+", metavar="PATH", help="label files or folders searched recursively")
    parser.add_argument("--out", default=".", metavar="DIR", help="where report.json and report.png go "
                        "(default: the current folder)")
    parser.add_argument("--confidence", type=float, default=0.95, help="interval confidence level (default 0.95)")
    return parser


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(argv)

    def body() -> int:
        if not 0 < args.confidence < 1:
            raise CliError(f"--confidence {args.confidence!r} is invalid: it must be between 0 and 1")
        try:
            report = build_report(args.paths, args.confidence)
        except (FileNotFoundError, ValueError) as exc:
            raise CliError(str(exc)) from None
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        img, bars = draw_report(report)
        report["plot"] = {"file": str(out / "report.png"), "bars": bars}
        plot.save_png(out / "report.png", img)
        (out / "report.json").write_text(json.dumps(report, indent=2) + "\n")
        print(format_report(report))
        print(f"\nwrote {out / 'report.json'} and {out / 'report.png'}")
        return 0

    run_tool(PROG, body)
