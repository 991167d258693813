"""lerobot-rollout as its console script runs it, with each chunk an ACT policy computes timed where it runs:
beside the robot's cameras, the simulated world and LeRobot's own loop, on the same cores (issue 20, item 7).

Run: python benchmarks/timed_rollout.py OUT_FILE [lerobot-rollout arguments...]
Writes one line per chunk-computing `ACTPolicy.select_action` call (the calls whose action queue was empty;
the others only pop an action), in ms, to OUT_FILE when the rollout ends. The preprocessor and
postprocessor are not in it (benchmarks/bench_realtime.py's standalone timing has them). Used by
benchmarks/bench_realtime.py.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def chunk_timer(times: list[float]) -> Iterator[list[float]]:
    """While open, every chunk-computing `ACTPolicy.select_action` call appends its time (ms) to `times`."""
    from lerobot.policies.act.modeling_act import ACTPolicy

    select_action = ACTPolicy.select_action

    def timed(self: ACTPolicy, *args, **kwargs):
        # not predict_action_chunk: lerobot-rollout's torch.compile wraps that method, and would trace the timer
        computes = len(getattr(self, "_action_queue", ())) == 0
        start = time.perf_counter()
        action = select_action(self, *args, **kwargs)
        if computes:
            times.append((time.perf_counter() - start) * 1e3)
        return action

    ACTPolicy.select_action = timed
    try:
        yield times
    finally:
        ACTPolicy.select_action = select_action


def main() -> int:
    if len(sys.argv) < 2 or sys.argv[1].startswith("-"):
        print("usage: timed_rollout.py OUT_FILE [lerobot-rollout arguments...]", file=sys.stderr)
        return 2
    out = Path(sys.argv[1])
    from lerobot.scripts.lerobot_rollout import main as rollout

    sys.argv = ["lerobot-rollout", *sys.argv[2:]]
    with chunk_timer([]) as times:
        try:
            return rollout()
        finally:
            out.write_text("".join(f"{t:.3f}\n" for t in times))


if __name__ == "__main__":
    sys.exit(main())
