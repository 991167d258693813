"""The training loss curve of a lerobot-train run, from its console log (wandb off): loss, L1 and KL terms.

lerobot-train prints one line every `--log_freq` steps with the step in rounded form (`step:6K`), so the
k-th line is taken as step k * log_freq.
Run: .venv/bin/python examples/plot_training_loss.py LOG --log_freq 100 --out loss.png
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

LINE = re.compile(r"ot_train\.py:\d+ step:\S+ .*?\bloss:([0-9.]+).*?\bl1_loss:([0-9.]+)(?:.*?\bkld_loss:([0-9.]+))?")


def read_log(path: Path) -> np.ndarray:
    """(lines, 3) array of loss, l1_loss, kld_loss (NaN where absent), one row per logged step."""
    text = path.read_text(errors="replace").replace("\r", "\n")
    rows = [(float(a), float(b), float(c) if c else np.nan) for a, b, c in LINE.findall(text)]
    if not rows:
        raise SystemExit(f"{path}: no lerobot-train loss lines found")
    return np.array(rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("log", type=Path)
    ap.add_argument("--log_freq", type=int, default=100)
    ap.add_argument("--out", type=Path, default=Path("loss.png"))
    args = ap.parse_args()
    rows = read_log(args.log)
    steps = args.log_freq * np.arange(1, len(rows) + 1)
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
