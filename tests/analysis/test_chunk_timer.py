"""benchmarks/timed_rollout.py's timer (issue 20, item 7: chunk inference timed inside lerobot-rollout): it
times exactly the select_action calls that compute a chunk, changes no action, and leaves ACTPolicy as it was."""

from __future__ import annotations

import sys
from pathlib import Path

import torch
from lerobot.policies.act.modeling_act import ACTPolicy
from test_attention import act_policy, batch

sys.path.insert(0, str(Path(__file__).parents[2] / "benchmarks"))
from timed_rollout import chunk_timer  # noqa: E402


def test_the_timer_times_each_computed_chunk_and_changes_no_action():
    plain, timed = act_policy(), act_policy()
    for policy in (plain, timed):
        policy.config.n_action_steps = 3  # of the 6-action chunk: a chunk computed at calls 1, 4 and 7
        policy.reset()
    untouched = ACTPolicy.select_action
    with torch.inference_mode():
        expected = [plain.select_action(batch(1)) for _ in range(7)]
        with chunk_timer([]) as times:
            actions = [timed.select_action(batch(1)) for _ in range(7)]
    assert len(times) == 3 and all(t > 0 for t in times)
    for a, b in zip(actions, expected, strict=True):  # two forward passes: float32's tolerance, not bits (issue 21)
        torch.testing.assert_close(a, b)
    assert ACTPolicy.select_action is untouched
