"""One analysis set-up (a policy, an occluder, the bands and time patches) applied to observations: the
band profile of a frame, the time-frequency map of a frame, each with ACT's attention where it has one,
and running totals of the work done."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from .attention import ACTAttention
from .bands import Band
from .occlusion import occlusion_sensitivity


@dataclass
class FrameResult:
    sensitivity: np.ndarray  # (bands,) or, for a map, (bands, time patches)
    attention: np.ndarray | None  # (h, w) the reference's attention on the tactile tokens, None without


class Analyser:
    def __init__(self, predictor: Any, attention: ACTAttention | None, image_key: str, bands: list[Band],
                 groups: list[slice], fill: torch.Tensor, batch_size: int) -> None:
        self.predictor, self.attention, self.image_key = predictor, attention, image_key
        self.bands, self.groups, self.fill, self.batch_size = bands, groups, fill, batch_size
        self.calls = self.observations = 0
        self.noise_floor = 0.0
        self.chunk_shape: tuple[int, ...] = ()

    def __enter__(self) -> Analyser:
        if self.attention is not None:
            self.attention.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        if self.attention is not None:
            self.attention.__exit__(*exc)

    def profile(self, observation: dict[str, Any]) -> FrameResult:
        """Each band occluded over the image's whole time span."""
        return self._run(observation, [(b.rows, slice(None)) for b in self.bands])

    def map(self, observation: dict[str, Any]) -> FrameResult:
        """Each (band, time patch) occluded; sensitivity (bands, patches), lowest band first."""
        result = self._run(observation, [(b.rows, g) for b in self.bands for g in self.groups])
        result.sensitivity = result.sensitivity.reshape(len(self.bands), len(self.groups))
        return result

    def _run(self, observation: dict[str, Any], regions: list) -> FrameResult:
        cells: list[np.ndarray] = []
        read = None if self.attention is None else (lambda: cells.append(self.attention.tactile()[0]))
        s = occlusion_sensitivity(self.predictor, observation, self.image_key, regions, self.fill, self.batch_size,
                                  after_first=read)
        self.calls += s.calls
        self.observations += s.observations
        self.noise_floor = max(self.noise_floor, s.noise_floor)
        self.chunk_shape = s.reference.shape
        return FrameResult(s.values, cells[0] if cells else None)
