"""Profiles averaged over time, then over episodes: per episode the mean over its analysed frames, per box
class the mean over its successful episodes, with the spread between those episodes."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..episodes import CONTENT_CLASSES


def spread(profiles: Sequence[np.ndarray]) -> dict[str, Any]:
    """Mean, sample standard deviation (ddof 1; 0 for one profile), min and max over `profiles`, elementwise."""
    if not profiles:
        return {"n": 0, "mean": None, "std": None, "min": None, "max": None}
    a = np.asarray(profiles, dtype=float)
    return {"n": len(a), "mean": a.mean(axis=0).tolist(), "std": (a.std(axis=0, ddof=1) if len(a) > 1
                                                                    else np.zeros(a.shape[1:])).tolist(),
            "min": a.min(axis=0).tolist(), "max": a.max(axis=0).tolist()}


def timeline(episodes: Sequence[dict[str, Any]], key: str) -> dict[str, Any]:
    """Per analysed frame position (the same frame numbers in every episode), the mean profile over the
    episodes that reach it: how the profile evolves through an episode."""
    longest = max((len(e["frames"]) for e in episodes), default=0)
    frames, means, counts = [], [], []
    for i in range(longest):
        rows = [e[key][i] for e in episodes if len(e["frames"]) > i]
        frames.append(next(e["frames"][i] for e in episodes if len(e["frames"]) > i))
        means.append(np.mean(rows, axis=0).tolist())
        counts.append(len(rows))
    return {"frames": frames, "mean": means, "episodes": counts}


def _cell(entry: dict[str, Any], i: int, digits: int = 3) -> str:
    return "-" if not entry["n"] else f"{entry['mean'][i]:.{digits}f} ± {entry['std'][i]:.{digits}f}"


def _peak_time(t: dict[str, Any], fps: float) -> str:
    if not t["frames"]:
        return "-"
    totals = [float(np.sum(m)) for m in t["mean"]]
    return f"{t['frames'][int(np.argmax(totals))] / fps:.1f} s"


def markdown(result: dict[str, Any]) -> str:
    """The class profiles as Markdown tables (for docs/results.md)."""
    classes, bands, fps = result["classes"], result["bands"], result["dataset"]["fps"]
    shown = [c for c in CONTENT_CLASSES if c in classes]
    head = "| " + " | ".join(f"{c} (n={classes[c]['sensitivity']['n']})" for c in shown) + " |"
    rule = "|---|" + "---:|" * len(shown)
    m = result["method"]
    lines = [f"Policy `{result['policy']['path']}` ({result['policy']['type']}), dataset `{result['dataset']['root']}`,"
             f" {len(result['episodes'])} episodes; occluder {m['occluder']}; {m['normalisation']}; "
             f"every {m['frame_stride']}th frame; noise floor {m['noise_floor']:.2g}; "
             f"{m.get('determinism', 'determinism not stated')}.", "",
             "Occlusion sensitivity (L2 change of the action chunk, normalised units), mean ± sd over the "
             "successful episodes of each class:", "", "| band (Hz) " + head, rule]
    for i, b in enumerate(bands):
        lines.append(f"| {max(b['f_lo'], 0):.0f}-{b['f_hi']:.0f} | "
                     + " | ".join(_cell(classes[c]["sensitivity"], i) for c in shown) + " |")
    lines.append("| frame time of the largest total | "
                 + " | ".join(_peak_time(classes[c]["sensitivity_timeline"], fps) for c in shown) + " |")
    if result["attention"]["available"]:
        lines += ["", "ACT attention of the action queries on the tactile tokens of each feature-map row (share of "
                  "all the queries' attention), mean ± sd over the successful episodes:", "",
                  "| token row (Hz) " + head, rule]
        for i, (lo, hi) in enumerate(result["attention"]["token_hz"]):
            lines.append(f"| {max(lo, 0):.0f}-{hi:.0f} | "
                         + " | ".join(_cell(classes[c]["attention"], i) for c in shown) + " |")
        lines.append("| whole tactile image | " + " | ".join(_cell(classes[c]["attention_share"], 0)
                                                             for c in shown) + " |")
        lines.append("| frame time of the largest share | "
                     + " | ".join(_peak_time(classes[c]["attention_timeline"], fps) for c in shown) + " |")
    else:
        lines += ["", f"Attention: not available ({result['attention']['reason']})."]
    t = result["timing"]
    lines += ["", f"{t['observations']} observations in {t['analysis_s']:.0f} s ({t['ms_per_observation']:.0f} ms "
              f"each, {t['device']}, {t['torch_threads']} threads)."]
    return "\n".join(lines) + "\n"


def class_summaries(episodes: Sequence[dict[str, Any]], has_attention: bool) -> dict[str, dict[str, Any]]:
    """For each content class: its successful episodes' sensitivity (and attention) profiles averaged,
    with their spread, and the timelines."""
    out = {}
    for c in CONTENT_CLASSES:
        mine = [e for e in episodes if e["class"] == c and e["success"]]
        entry: dict[str, Any] = {
            "episodes": [e["episode"] for e in mine],
            "left_out_unsuccessful": [e["episode"] for e in episodes if e["class"] == c and not e["success"]],
            "sensitivity": spread([np.asarray(e["profile"]) for e in mine]),
            "sensitivity_timeline": timeline(mine, "sensitivity"),
        }
        if has_attention:
            entry["attention"] = spread([np.asarray(e["attention"]["profile"]) for e in mine])
            entry["attention_share"] = spread([np.asarray([e["attention"]["share_mean"]]) for e in mine])
            entry["attention_timeline"] = timeline([{"frames": e["frames"], "tokens": e["attention"]["tokens"]}
                                                    for e in mine], "tokens")
        out[c] = entry
    return out
