"""ACT's cross-attention read through forward hooks on LeRobot's stock ACTPolicy (a real forward pass of
the real model, randomly initialised): the weights are softmax weights, the token layout is the model's,
and reading them changes nothing."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.policies.act.configuration_act import ACTConfig
from lerobot.policies.act.modeling_act import ACTPolicy
from lerobot.utils.constants import ACTION, OBS_STATE

from spectrobot_lerobot.analysis.attention import ACTAttention, AttentionUnavailable, rows_profile, token_rows

TOP, TACTILE = "observation.images.top", "observation.images.tactile"


def act_policy(n_decoder_layers: int = 1) -> ACTPolicy:
    torch.manual_seed(0)
    config = ACTConfig(
        device="cpu", pretrained_backbone_weights=None, dim_model=32, dim_feedforward=64, n_heads=4,
        n_encoder_layers=1, n_decoder_layers=n_decoder_layers, n_vae_encoder_layers=1, chunk_size=6,
        n_action_steps=6, push_to_hub=False,
        input_features={OBS_STATE: PolicyFeature(FeatureType.STATE, (6,)),
                        TOP: PolicyFeature(FeatureType.VISUAL, (3, 32, 64)),
                        TACTILE: PolicyFeature(FeatureType.VISUAL, (3, 112, 96))},
        output_features={ACTION: PolicyFeature(FeatureType.ACTION, (6,))})
    return ACTPolicy(config).eval()


def batch(n: int = 3) -> dict:
    g = torch.Generator().manual_seed(2)
    return {OBS_STATE: torch.randn(n, 6, generator=g), TOP: torch.randn(n, 3, 32, 64, generator=g),
            TACTILE: torch.randn(n, 3, 112, 96, generator=g)}


@pytest.mark.parametrize("layers", [1, 2])
def test_attention_of_a_real_act_forward_pass_is_softmax_weights_over_the_models_tokens(layers):
    policy = act_policy(layers)
    with torch.inference_mode():
        plain = policy.predict_action_chunk(batch())
        with ACTAttention(policy, TACTILE) as attention:
            hooked = policy.predict_action_chunk(batch())
        after = policy.predict_action_chunk(batch())
    torch.testing.assert_close(hooked, plain, rtol=0, atol=0)  # hooks only read
    torch.testing.assert_close(after, plain, rtol=0, atol=0)  # and are gone afterwards
    assert attention.shapes == [(1, 2), (4, 3)]  # ResNet18 layer4 of 32x64 and 112x96: stride 32
    w = attention.weights
    assert w.shape == (3, 6, 1 + 1 + 2 + 12)  # batch, action queries, [latent, state, top 1x2, tactile 4x3]
    assert torch.all(w >= 0)
    torch.testing.assert_close(w.sum(dim=-1), torch.ones(3, 6, dtype=w.dtype), rtol=0, atol=1e-6)
    cells = attention.tactile()
    assert cells.shape == (3, 4, 3)
    np.testing.assert_allclose(cells.sum(axis=(1, 2)), w[:, :, 4:].sum(-1).mean(-1).numpy(), atol=1e-12)
    assert np.all((cells.sum(axis=(1, 2)) > 0) & (cells.sum(axis=(1, 2)) < 1))
    rows = rows_profile(cells, 112)
    np.testing.assert_allclose(rows.sum(axis=-1), cells.sum(axis=(1, 2)), atol=1e-12)  # mass kept
    np.testing.assert_allclose(rows[:, 96:].sum(-1), cells[:, 3].sum(-1), atol=1e-12)  # last map row: rows 96..111


def test_token_rows_follow_the_backbone_stride():
    assert token_rows(112, 4) == [(0, 32), (32, 64), (64, 96), (96, 112)]
    assert token_rows(224, 7) == [(32 * r, 32 * r + 32) for r in range(7)]
    assert token_rows(32, 1) == [(0, 32)]
    assert token_rows(112, 7) == [(16 * r, 16 * r + 16) for r in range(7)]  # replace_final_stride_with_dilation
    assert token_rows(10, 3) == [(0, 4), (4, 8), (8, 10)]  # a stride-4 map
    assert token_rows(10, 4) == [(0, 2), (2, 5), (5, 8), (8, 10)]  # no power-of-two stride fits: split evenly


def test_policies_without_query_attention_are_named():
    class Other:
        name = "diffusion"

    with pytest.raises(AttentionUnavailable, match="policy type 'diffusion' has no attention"):
        ACTAttention(Other(), TACTILE)
    with pytest.raises(AttentionUnavailable, match="is not one of the policy's cameras"):
        ACTAttention(act_policy(), "observation.images.wrist")
