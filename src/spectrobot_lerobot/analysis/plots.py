"""The saliency figures: plain matplotlib Figures rendered by Agg (no pyplot, no GUI backend), frequency
axes in Hz, time axes in seconds before the frame (the newest column ends at 0 s, as spectrobot-view
draws it) or in episode time."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter

from ..episodes import CONTENT_CLASSES

COLORS = {"empty": "tab:gray", "1_spacer": "tab:blue", "7_spacers": "tab:green", "7_nuts": "tab:red"}


def _band_edges(bands: list[dict[str, Any]]) -> np.ndarray:
    return np.array([bands[0]["f_lo"], *(b["f_hi"] for b in bands)])


def _steps(ax: Any, edges: np.ndarray, values: np.ndarray, **kw: Any) -> None:
    ax.stairs(values, edges, **kw)


def _hz(ax: Any, axis: str = "x") -> None:
    fmt = FuncFormatter(lambda v, _: f"{v / 1000:g} k" if abs(v) >= 1000 else f"{v:g}")
    (ax.xaxis if axis == "x" else ax.yaxis).set_major_formatter(fmt)


def save_map(path: Path, m: dict[str, Any], bands: list[dict[str, Any]], image: np.ndarray,
             tokens: list[list[int]] | None, settings: dict[str, Any]) -> None:
    """The frame's tactile image, its time-frequency occlusion map and (ACT) attention map, same axes."""
    t_edges = np.asarray(m["time_edges_s"])
    f_lo, f_hi = settings["row_edges_hz"][-1], settings["row_edges_hz"][0]
    panels = 3 if m.get("attention") is not None else 2
    fig = Figure(figsize=(4.6 * panels, 3.8), layout="constrained")
    axes = fig.subplots(1, panels)
    ax = axes[0]
    ax.imshow(image, cmap="gray", vmin=0, vmax=255, aspect="auto",
              extent=(settings["image_time_edges_s"][0], settings["image_time_edges_s"][1], f_lo, f_hi))
    ax.set_title("tactile image")
    mesh = axes[1].pcolormesh(t_edges, _band_edges(bands), np.asarray(m["sensitivity"]), cmap="magma",
                              shading="flat")
    fig.colorbar(mesh, ax=axes[1], label="chunk change (L2, normalised)")
    axes[1].set_title(f"occlusion ({m['occluder']})")
    if panels == 3:
        cells = np.asarray(m["attention"])
        h, w = cells.shape
        row_hz = [[settings["row_edges_hz"][a], settings["row_edges_hz"][b]] for a, b in tokens]
        f_edges = np.array([row_hz[-1][1], *(r[0] for r in reversed(row_hz))])
        tw = np.asarray(m["attention_time_edges_s"])  # each cell's nominal footprint, as for the rows
        mesh = axes[2].pcolormesh(tw, f_edges, cells[::-1], cmap="viridis", shading="flat")
        fig.colorbar(mesh, ax=axes[2], label="attention (mean over action queries)")
        axes[2].set_title(f"ACT attention ({h} x {w} tokens)")
    for ax in axes:
        ax.set_xlabel("time before the frame (s)")
        ax.set_ylabel("frequency (Hz)")
        ax.set_ylim(f_lo, f_hi)
        _hz(ax, "y")
    fig.suptitle(f"episode {m['episode']} ({m['class']}), frame {m['frame']} (t = {m['time_s']:.2f} s)")
    fig.savefig(path, dpi=110)


def save_episode_profiles(path: Path, episodes: list[dict[str, Any]], bands: list[dict[str, Any]]) -> None:
    """Every analysed episode's time-averaged sensitivity profile, coloured by its class."""
    fig = Figure(figsize=(7.5, 4), layout="constrained")
    ax = fig.subplots()
    edges = _band_edges(bands)
    seen = set()
    for e in episodes:
        label = None if e["class"] in seen else e["class"]
        seen.add(e["class"])
        _steps(ax, edges, np.asarray(e["profile"]), color=COLORS.get(e["class"], "k"), alpha=0.6,
               linestyle="-" if e["success"] else ":", label=label)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("chunk change (L2, normalised)")
    ax.set_title("Occlusion sensitivity per episode, averaged over its frames (dotted: unsuccessful)")
    _hz(ax)
    ax.legend(fontsize=8)
    fig.savefig(path, dpi=110)


def save_class_profiles(path: Path, classes: dict[str, Any], bands: list[dict[str, Any]],
                        token_hz: list[list[float]] | None) -> None:
    """Per class, the mean profile over its successful episodes with +-1 standard deviation: occlusion
    sensitivity per band, and (ACT) attention per feature-map row."""
    panels = 2 if token_hz is not None else 1
    fig = Figure(figsize=(7 * panels, 4), layout="constrained")
    axes = fig.subplots(1, panels, squeeze=False)
    edges = _band_edges(bands)
    centres = (edges[:-1] + edges[1:]) / 2
    for c in CONTENT_CLASSES:
        s = classes[c]["sensitivity"]
        if not s["n"]:
            continue
        mean, std = np.asarray(s["mean"]), np.asarray(s["std"])
        axes[0, 0].plot(centres, mean, color=COLORS[c], marker=".", label=f"{c} (n={s['n']})")
        axes[0, 0].fill_between(centres, mean - std, mean + std, color=COLORS[c], alpha=0.15)
        if token_hz is not None:
            a = classes[c]["attention"]
            lo = np.array([t[0] for t in token_hz])
            hi = np.array([t[1] for t in token_hz])
            order = np.argsort(lo)
            t_edges = np.array([*lo[order], hi[order][-1]])
            mean, std = np.asarray(a["mean"])[order], np.asarray(a["std"])[order]
            axes[0, 1].stairs(mean, t_edges, color=COLORS[c], label=f"{c} (n={a['n']})")
            axes[0, 1].stairs(mean + std, t_edges, baseline=mean - std, color=COLORS[c], alpha=0.15, fill=True)
    axes[0, 0].set_ylabel("chunk change (L2, normalised)")
    axes[0, 0].set_title("Occlusion sensitivity, mean over successful episodes (+-1 sd)")
    if token_hz is not None:
        axes[0, 1].set_ylabel("attention on the tactile row's tokens")
        axes[0, 1].set_title("ACT attention per feature-map row (+-1 sd)")
    for ax in axes[0]:
        ax.set_xlabel("frequency (Hz)")
        _hz(ax)
        if ax.has_data():
            ax.legend(fontsize=8)
        else:
            ax.text(0.5, 0.5, "no successful episodes", transform=ax.transAxes, ha="center")
    fig.savefig(path, dpi=110)


def save_timelines(path: Path, classes: dict[str, Any], bands: list[dict[str, Any]], fps: float) -> None:
    """Per class, the band sensitivity through the episode (mean over its successful episodes)."""
    shown = [c for c in CONTENT_CLASSES if classes[c]["sensitivity"]["n"]]
    if not shown:
        return
    fig = Figure(figsize=(3.6 * len(shown), 3.6), layout="constrained")
    axes = fig.subplots(1, len(shown), squeeze=False)
    edges = _band_edges(bands)
    top = max(np.max(classes[c]["sensitivity_timeline"]["mean"]) for c in shown)
    for ax, c in zip(axes[0], shown, strict=True):
        t = classes[c]["sensitivity_timeline"]
        frames = np.asarray(t["frames"], dtype=float)
        step = frames[1] - frames[0] if len(frames) > 1 else 1.0
        t_edges = np.append(frames - step / 2, frames[-1] + step / 2) / fps
        mesh = ax.pcolormesh(t_edges, edges, np.asarray(t["mean"]).T, cmap="magma", vmin=0, vmax=top)
        ax.set_title(f"{c} (n={classes[c]['sensitivity']['n']})")
        ax.set_xlabel("episode time (s)")
        ax.set_ylabel("frequency (Hz)")
        _hz(ax, "y")
    fig.colorbar(mesh, ax=axes[0, -1], label="chunk change (L2, normalised)")
    fig.savefig(path, dpi=110)
