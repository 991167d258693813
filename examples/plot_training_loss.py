"""The training loss curve of a lerobot-train run, from its console log (wandb off): loss, L1 and KL terms.

lerobot-train prints one line every `--log_freq` steps with the step rounded (`step:6K`); the exact step comes
from the progress bar just before it (`n/total`) and the run's `'steps': N` in its config dump (a resumed run
counts `total = N - start`). A log that holds a run and its `--resume=true` continuations (appended) gives one
curve: where steps repeat (a run that went past its last checkpoint), the later run wins.
Run: .venv/bin/python examples/plot_training_loss.py LOG --out loss.png
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

TOKEN = re.compile(
    r"'steps': (\d+)"  # a run's config dump
    r"|(\d+)/(\d+) \["  # the progress bar: n/total [
    r"|ot_train\.py:\d+ step:\S+ .*?\bloss:([0-9.]+).*?\bl1_loss:([0-9.]+)(?:.*?\bkld_loss:([0-9.]+))?")


def read_log(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Steps and a (steps, 3) array of loss, l1_loss, kld_loss (NaN where absent)."""
    text = path.read_text(errors="replace").replace("\r", "\n")
    by_step: dict[int, tuple[float, float, float]] = {}
    run_steps = bar = bar_total = None
    for m in TOKEN.finditer(text):
        if m[1]:
            run_steps = int(m[1])
        elif m[2]:
            bar, bar_total = int(m[2]), int(m[3])
        elif bar is not None and run_steps is not None:
            by_step[run_steps - bar_total + bar] = (float(m[4]), float(m[5]), float(m[6]) if m[6] else np.nan)
    if not by_step:
        raise SystemExit(f"{path}: no lerobot-train loss lines (with their progress bar and config) found")
    steps = np.array(sorted(by_step))
    return steps, np.array([by_step[s] for s in steps])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("log", type=Path)
    ap.add_argument("--out", type=Path, default=Path("loss.png"))
    args = ap.parse_args()
    steps, rows = read_log(args.log)
    fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
    ax.semilogy(steps, rows[:, 0], label="loss (L1 + 10 x KL)", color="black")
    ax.semilogy(steps, rows[:, 1], label="L1 (action chunk)", color="tab:blue", alpha=0.8)
    if not np.isnan(rows[:, 2]).all():
        ax.semilogy(steps, rows[:, 2], label="KL (VAE)", color="tab:orange", alpha=0.8)
    ax.set_xlabel("training step")
    ax.set_ylabel("loss")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    ax.set_title(f"lerobot-train, {args.log.name}: {len(rows)} logged steps, last loss {rows[-1, 0]:.4f}")
    fig.savefig(args.out, dpi=150)
    print(f"{len(rows)} logged steps (to step {steps[-1]}); first loss {rows[0, 0]:.3f}, last {rows[-1, 0]:.4f}; "
          f"wrote {args.out}")


if __name__ == "__main__":
    main()
