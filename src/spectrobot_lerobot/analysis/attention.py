"""ACT's attention from its action queries onto the tactile image's tokens, read through forward hooks on
the stock model (no LeRobot code is patched or copied).

In LeRobot's ACT the transformer encoder's output is a token sequence [latent, (state), (env state),
camera 1's feature-map cells, camera 2's, ...] (cameras in `config.image_features` order, each (h, w)
cells of its ResNet's last feature map, row-major). The decoder's `chunk_size` action queries read that
sequence through the cross-attention (`multihead_attn`) of each decoder layer; the last layer feeds the
action head, so its weights are the ones read here. nn.MultiheadAttention returns them (softmax over the
tokens, averaged over heads) when `need_weights` is true, which is ACT's call. A hook on the backbone
records each camera's feature-map size, so the token layout is the model's own, not assumed.

A tactile token (r, c) is mapped back to the image rows its feature-map row stands for: with the
backbone's stride s (32 for ResNet layer4; a power of two with ceil(H / s) = h), row r covers image rows
[r s, min((r + 1) s, H)). That is the cell's nominal footprint: its receptive field is far wider, so the
frequency resolution of attention is the feature map's (h rows), never the image's.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch


class AttentionUnavailable(Exception):
    """The policy has no attention from action queries onto image tokens that this module can read."""


def token_rows(height: int, rows: int) -> list[tuple[int, int]]:
    """Image rows [start, stop) of each of a feature map's `rows` rows for an image `height` rows high."""
    stride = 2 ** math.ceil(math.log2(height / rows)) if rows < height else 1
    if math.ceil(height / stride) != rows:  # not a power-of-two strided map: split the rows evenly
        edges = np.linspace(0, height, rows + 1).round().astype(int)
        return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True)]
    return [(r * stride, min((r + 1) * stride, height)) for r in range(rows)]


class ACTAttention:
    """Context manager: while active, every forward pass of `policy` (an ACTPolicy) records the last
    decoder layer's cross-attention weights; `tactile()` returns them on `image_key`'s tokens."""

    def __init__(self, policy: Any, image_key: str) -> None:
        if getattr(policy, "name", None) != "act":
            raise AttentionUnavailable(
                f"policy type {getattr(policy, 'name', type(policy).__name__)!r} has no attention from action "
                "queries onto image tokens to read out (implemented for ACT; diffusion's image encoder is a "
                "ResNet with spatial softmax feeding a U-Net; the VLAs' attention runs over their VLM's "
                "tokens and is not read out here): the occlusion analysis covers it")
        config = policy.config
        cameras = list(config.image_features)
        if image_key not in cameras:
            raise AttentionUnavailable(f"{image_key!r} is not one of the policy's cameras {cameras}")
        self.policy, self.image_key = policy, image_key
        self.camera = cameras.index(image_key)
        self.n_cameras = len(cameras)
        self.leading = 1 + bool(config.robot_state_feature) + bool(config.env_state_feature)
        self.layer = policy.model.decoder.layers[-1].multihead_attn
        self._handles: list[Any] = []
        self._shapes: list[tuple[int, int]] = []
        self.weights: torch.Tensor | None = None  # (B, queries, tokens) of the last forward pass
        self.shapes: list[tuple[int, int]] = []

    def __enter__(self) -> ACTAttention:
        model = self.policy.model
        self._handles = [model.register_forward_pre_hook(self._start),
                         model.backbone.register_forward_hook(self._backbone),
                         self.layer.register_forward_hook(self._attention)]
        return self

    def __exit__(self, *exc: object) -> None:
        for handle in self._handles:
            handle.remove()
        self._handles = []

    def _start(self, module: Any, args: Any) -> None:
        self._shapes = []

    def _backbone(self, module: Any, args: Any, output: Any) -> None:
        self._shapes.append(tuple(output["feature_map"].shape[-2:]))

    def _attention(self, module: Any, args: Any, output: Any) -> None:
        weights = output[1]
        if weights is None:
            raise AttentionUnavailable("the decoder's cross-attention returned no weights (need_weights=False)")
        self.weights = weights.detach().to("cpu", torch.float64)
        self.shapes = list(self._shapes)

    def tactile(self) -> np.ndarray:
        """(B, h, w): the last pass's attention on the tactile tokens, averaged over the action queries.
        Each query's weights over all tokens sum to 1; this is the tactile image's share of them."""
        if self.weights is None or len(self.shapes) != self.n_cameras:
            raise AttentionUnavailable("no ACT forward pass was recorded")
        tokens = self.leading + sum(h * w for h, w in self.shapes)
        if self.weights.shape[-1] != tokens:
            raise AttentionUnavailable(f"the cross-attention has {self.weights.shape[-1]} keys, the model's layout "
                                       f"{tokens} ({self.leading} + cameras {self.shapes}): unknown token layout")
        start = self.leading + sum(h * w for h, w in self.shapes[:self.camera])
        h, w = self.shapes[self.camera]
        cells = self.weights[:, :, start:start + h * w].mean(dim=1)
        return cells.reshape(-1, h, w).numpy()


def rows_profile(cells: np.ndarray, height: int) -> np.ndarray:
    """(..., height) attention per image row from (..., h, w) token attention: each feature-map row's
    mass (summed over time) spread evenly over the image rows it stands for, so the rows sum to the same
    total as the tokens."""
    rows = token_rows(height, cells.shape[-2])
    mass = cells.sum(axis=-1)
    out = np.zeros((*cells.shape[:-2], height))
    for r, (a, b) in enumerate(rows):
        out[..., a:b] = mass[..., r:r + 1] / (b - a)
    return out
