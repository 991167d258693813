"""How much CPU does the simulated world take, per content, while the expert shakes the box?

The real-time robot's world runs in the tactile source's thread, every 5 ms (`SimWorldSource.poll_interval_s`),
on the same cores as the policy in `lerobot-rollout`: what it costs is taken from the control loop. This steps
one expert episode per content in 5 ms blocks (the expert's action every 7 blocks, about 30 fps) and prints the
CPU seconds each simulated second took, the whole episode's, the sensor synthesis' share and the most impacts
ringing at once. No floor: it measures the simulator, which a real robot does not have.

Run: .venv/bin/python benchmarks/bench_sim_cost.py [--episode 1000] [--seconds 12] [--sample_rate 20000]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from spectrobot_lerobot.sim.expert import expert_action
from spectrobot_lerobot.sim.vibration import CONTENTS, Rattle, SensorSynth
from spectrobot_lerobot.sim.world import World

BLOCK_S = 0.005


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episode", type=int, default=1000)
    ap.add_argument("--seconds", type=float, default=12.0)
    ap.add_argument("--sample_rate", type=float, default=20_000.0)
    args = ap.parse_args()
    render_s = [0.0]
    render = SensorSynth.render

    def timed(self, *a, **k):
        start = time.process_time()
        out = render(self, *a, **k)
        render_s[0] += time.process_time() - start
        return out

    SensorSynth.render = timed  # type: ignore[method-assign]
    per_block = int(round(1.0 / BLOCK_S))
    for content in CONTENTS:
        world = World(0, args.sample_rate)
        ep = world.begin_episode(args.episode)
        ep.content, ep.rattle = content, Rattle(content, np.random.default_rng([0, args.episode, 23]))
        render_s[0], seconds, ringing = 0.0, [], 0
        start = second = time.process_time()
        for k in range(int(args.seconds / BLOCK_S)):
            if k % 7 == 0:
                world.set_targets(expert_action(ep, world.time, 0))
            world.step(BLOCK_S)
            ringing = max(ringing, len(world.synth._active))
            if (k + 1) % per_block == 0:
                now = time.process_time()
                seconds.append(now - second)
                second = now
        total = time.process_time() - start
        print(f"{content:10s} {total:.2f} s CPU for {args.seconds:g} s simulated (sensor synthesis "
              f"{render_s[0]:.2f} s), most impacts ringing at once {ringing}; ms per simulated second: "
              + " ".join(f"{1e3 * s:.0f}" for s in seconds))


if __name__ == "__main__":
    main()
