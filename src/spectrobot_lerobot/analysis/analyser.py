"""One analysis set-up (a policy, an occluder, the bands and time patches) applied to observations: the
band profile of a frame, the time-frequency map of a frame, each with ACT's attention where it has one,
and running totals of the work done.

Inside `with analyser:` torch runs its deterministic algorithms (restored on exit: the setting is the
process's), so the same inputs, settings and seed give the same numbers on the same machine;
`determinism` says what is promised."""

from __future__ import annotations

import os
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


def determinism_statement(device: str) -> str:
    """What the numbers promise, as saliency.json states it."""
    across = ("another CPU, BLAS kernel, thread count or torch build sums in another order: the numbers then "
              "differ by float rounding, of the order of the noise floor")
    if torch.device(device).type == "cpu":
        return ("deterministic on CPU (torch.use_deterministic_algorithms): the same inputs, settings and seed "
                f"give the same numbers on the same machine, torch build and thread count; {across}")
    return (f"deterministic on {device} where torch has deterministic kernels (torch.use_deterministic_algorithms, "
            f"warn_only: a warning names each op that is not); {across}")


class Analyser:
    def __init__(self, predictor: Any, attention: ACTAttention | None, image_key: str, bands: list[Band],
                 groups: list[slice], fill: torch.Tensor, batch_size: int) -> None:
        self.predictor, self.attention, self.image_key = predictor, attention, image_key
        self.bands, self.groups, self.fill, self.batch_size = bands, groups, fill, batch_size
        self.calls = self.observations = 0
        self.noise_floor = 0.0
        self.chunk_shape: tuple[int, ...] = ()
        params = next(iter(predictor.policy.parameters()), None) if hasattr(predictor, "policy") else None
        self.device = "cpu" if params is None else str(params.device)
        self.determinism = determinism_statement(self.device)
        self._saved: tuple[bool, bool] | None = None

    def __enter__(self) -> Analyser:
        self._saved = (torch.are_deterministic_algorithms_enabled(),
                       torch.is_deterministic_algorithms_warn_only_enabled())
        if torch.device(self.device).type == "cuda":
            # cuBLAS is deterministic only with a fixed workspace (read when its first handle is made)
            os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")
        torch.use_deterministic_algorithms(True, warn_only=torch.device(self.device).type != "cpu")
        if self.attention is not None:
            self.attention.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        try:
            if self.attention is not None:
                self.attention.__exit__(*exc)
        finally:
            if self._saved is not None:
                torch.use_deterministic_algorithms(self._saved[0], warn_only=self._saved[1])
                self._saved = None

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
