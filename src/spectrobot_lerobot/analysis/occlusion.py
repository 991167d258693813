"""Occlusion sensitivity: how far the predicted action chunk moves when one region of the tactile image is
replaced by an occluder, as the L2 norm of the chunk's change (all steps, all joints) in the policy's
normalised action units.

Every batch sent to the policy starts with the unoccluded observation itself, and each occluded copy is
compared with the reference of its own batch: a batch's elements are computed together, so numerical
differences between batch sizes never pass for sensitivity. How much the reference itself varies from
batch to batch is returned as the noise floor.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

Region = tuple[slice, slice]  # (rows, columns) of the image


def occlude(image: torch.Tensor, regions: Sequence[Region], fill: torch.Tensor) -> torch.Tensor:
    """(len(regions), *image.shape): copies of `image` (..., C, H, W) with each region set to `fill`
    (C, H, W), in every observation step where the image holds a history."""
    out = image.unsqueeze(0).repeat(len(regions), *([1] * image.ndim)).clone()
    for k, (rows, cols) in enumerate(regions):
        out[k, ..., rows, cols] = fill[..., rows, cols]
    return out


@dataclass
class Sensitivity:
    values: np.ndarray  # (regions,) L2 change of the chunk per occluded region
    reference: np.ndarray  # (steps, action_dim) the unoccluded chunk, normalised units
    noise_floor: float  # largest L2 change of the reference between batches
    calls: int  # policy calls made
    observations: int  # observations sent (references included)


def _expand(observation: dict[str, Any], n: int) -> dict[str, Any]:
    """A batch of n copies of a one-element observation."""
    out: dict[str, Any] = {}
    for key, value in observation.items():
        if torch.is_tensor(value):
            out[key] = value.expand(n, *value.shape[1:]).clone()
        elif isinstance(value, list):
            out[key] = value * n
        else:
            out[key] = value
    return out


def occlusion_sensitivity(predict: Callable[[dict[str, Any]], torch.Tensor], observation: dict[str, Any],
                          image_key: str, regions: Sequence[Region], fill: torch.Tensor, batch_size: int = 32,
                          after_first: Callable[[], None] | None = None) -> Sensitivity:
    """The chunk's change for each region of `observation[image_key]` occluded by `fill`.

    `observation` is one element (leading dimension 1, "task" a one-item list); `predict` maps a batch to
    (B, steps, action_dim) chunks. `after_first` runs right after the first batch (to read hooks then).
    """
    if batch_size < 2:
        raise ValueError(f"batch_size={batch_size!r} is invalid: it must be >= 2 (the reference and one occlusion)")
    image = observation[image_key][0]
    values = np.empty(len(regions))
    first: torch.Tensor | None = None
    floor = 0.0
    calls = sent = 0
    step = batch_size - 1
    for start in range(0, max(len(regions), 1), step):
        chunk = list(regions[start:start + step])
        batch = _expand(observation, len(chunk) + 1)
        if chunk:
            batch[image_key] = torch.cat([image.unsqueeze(0), occlude(image, chunk, fill)])
        out = predict(batch)
        calls, sent = calls + 1, sent + len(chunk) + 1
        if after_first is not None and start == 0:
            after_first()
        reference = out[0]
        if first is None:
            first = reference
        floor = max(floor, float(torch.linalg.vector_norm(reference - first)))
        if chunk:
            values[start:start + len(chunk)] = torch.linalg.vector_norm(out[1:] - reference, dim=(-2, -1)).numpy()
    assert first is not None
    return Sensitivity(values, first.numpy(), floor, calls, sent)
