"""Occlusion sensitivity on a hand-built policy whose chunk depends only on rows i..j (and columns a..b) of
the tactile image: the sensitivity must appear there and nowhere else. The policy runs between LeRobot's
own normaliser and unnormaliser pipelines, as a trained policy does."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import torch
from lerobot.configs.types import FeatureType, NormalizationMode, PolicyFeature
from lerobot.processor import NormalizerProcessorStep, PolicyProcessorPipeline, UnnormalizerProcessorStep
from lerobot.processor.converters import (
    batch_to_transition,
    policy_action_to_transition,
    transition_to_batch,
    transition_to_policy_action,
)
from lerobot.utils.constants import ACTION, OBS_STATE

from spectrobot_lerobot.analysis.analyser import Analyser
from spectrobot_lerobot.analysis.bands import column_groups, frequency_bands
from spectrobot_lerobot.analysis.occlusion import occlude, occlusion_sensitivity
from spectrobot_lerobot.analysis.predictor import ChunkPredictor
from spectrobot_lerobot.dsp.spectrogram import SpectrogramSettings

KEY = "observation.images.tactile"
H, W, STEPS, DIMS = 32, 48, 5, 3
ROWS, COLS = slice(10, 14), slice(20, 30)
SETTINGS = SpectrogramSettings(sample_rate=20_000.0, n_fft=256, height=H, width=W)
# What float32 rounding may leave of an occlusion the policy never sees, in normalised action units: the same
# input in another row of a batch, or in a batch of another size, may take another BLAS kernel (another order
# of the sums) on another CPU or thread count. A real sensitivity here is above 1e-3, an untouched one ~1e-7.
ROUNDING = 1e-5


class RowPolicy(torch.nn.Module):
    """Chunk = tanh(pixels[ROWS, COLS] @ M) (+ the start noise when `sampling`): nothing else of the image."""

    name = "rows"

    def __init__(self, sampling: bool = False) -> None:
        super().__init__()
        features = {OBS_STATE: PolicyFeature(FeatureType.STATE, (2,)),
                    KEY: PolicyFeature(FeatureType.VISUAL, (3, H, W))}
        self.config = SimpleNamespace(input_features=features, image_features={KEY: features[KEY]},
                                      output_features={ACTION: PolicyFeature(FeatureType.ACTION, (DIMS,))})
        if sampling:  # the attributes a diffusion config has: the predictor gives it one fixed noise draw
            self.config.horizon, self.config.noise_scheduler_type = STEPS, "DDPM"
        n = 3 * (ROWS.stop - ROWS.start) * (COLS.stop - COLS.start)
        self.m = torch.nn.Parameter(torch.randn(n, STEPS * DIMS, generator=torch.Generator().manual_seed(1)) / n**0.5)
        self.sampling = sampling

    def reset(self) -> None:
        pass

    def predict_action_chunk(self, batch: dict, noise: torch.Tensor | None = None) -> torch.Tensor:
        x = batch[KEY][..., ROWS, COLS].flatten(1)
        out = torch.tanh(x @ self.m).reshape(-1, STEPS, DIMS)
        if self.sampling:
            out = out + (noise if noise is not None else torch.randn_like(out))
        return out


def pipelines(action_std: float) -> tuple[PolicyProcessorPipeline, PolicyProcessorPipeline]:
    features = {OBS_STATE: PolicyFeature(FeatureType.STATE, (2,)), KEY: PolicyFeature(FeatureType.VISUAL, (3, H, W)),
                ACTION: PolicyFeature(FeatureType.ACTION, (DIMS,))}
    norm_map = {FeatureType.STATE: NormalizationMode.MEAN_STD, FeatureType.VISUAL: NormalizationMode.MEAN_STD,
                FeatureType.ACTION: NormalizationMode.MEAN_STD}
    stats = {OBS_STATE: {"mean": np.zeros(2), "std": np.ones(2)},
             KEY: {"mean": np.full((3, 1, 1), 0.4), "std": np.full((3, 1, 1), 0.2)},
             ACTION: {"mean": np.array([1.0, -2.0, 3.0]), "std": np.full(DIMS, action_std)}}
    pre = PolicyProcessorPipeline(steps=[NormalizerProcessorStep(features=features, norm_map=norm_map, stats=stats)],
                                  to_transition=batch_to_transition, to_output=transition_to_batch)
    post = PolicyProcessorPipeline(
        steps=[UnnormalizerProcessorStep(features={ACTION: features[ACTION]}, norm_map=norm_map, stats=stats)],
        to_transition=policy_action_to_transition, to_output=transition_to_policy_action)
    return pre, post


def observation() -> dict:
    g = torch.Generator().manual_seed(0)
    return {KEY: torch.rand(1, 3, H, W, generator=g), OBS_STATE: torch.zeros(1, 2), "task": ["shake"]}


def overlaps(a: slice, b: slice) -> bool:
    return a.start < b.stop and b.start < a.stop


@pytest.mark.parametrize("sampling", [False, True])
def test_sensitivity_is_where_the_policy_looks_and_nowhere_else(sampling):
    predictor = ChunkPredictor(RowPolicy(sampling), *pipelines(action_std=2.0))
    bands = frequency_bands(SETTINGS, 1000.0)
    fill = torch.zeros(3, H, W)
    result = occlusion_sensitivity(predictor, observation(), KEY, [(b.rows, slice(None)) for b in bands], fill,
                                   batch_size=4)  # several batches: each compared with its own reference
    inside = np.array([overlaps(b.rows, ROWS) for b in bands])
    assert 1 <= inside.sum() < len(bands)
    assert np.all(result.values[inside] > 1e-3)
    assert np.all(result.values[~inside] <= ROUNDING), result.values
    # measured between the batches (the last one is smaller): rounding at most, never the occlusions
    assert 0.0 <= result.noise_floor <= ROUNDING and result.reference.shape == (STEPS, DIMS)
    assert result.calls == int(np.ceil(len(bands) / 3)) and result.observations == len(bands) + result.calls

    groups = column_groups(W, 8)
    patches = [(b.rows, g) for b in bands for g in groups]
    grid = occlusion_sensitivity(predictor, observation(), KEY, patches, fill, batch_size=32).values
    grid = grid.reshape(len(bands), len(groups))
    expected = np.array([[overlaps(b.rows, ROWS) and overlaps(g, COLS) for g in groups] for b in bands])
    assert np.all(grid[expected] > 1e-4)
    assert np.all(grid[~expected] <= ROUNDING), grid


def test_without_the_fixed_noise_a_sampling_policy_would_show_sensitivity_everywhere():
    policy = RowPolicy(sampling=True)
    predictor = ChunkPredictor(policy, *pipelines(action_std=2.0))
    assert predictor.sampling.startswith("one fixed noise draw")
    predictor._noise = None  # what a naive loop does: every element samples its own noise
    bands = frequency_bands(SETTINGS, 1000.0)
    result = occlusion_sensitivity(predictor, observation(), KEY, [(b.rows, slice(None)) for b in bands],
                                   torch.zeros(3, H, W), batch_size=4)
    assert np.all(result.values > 0.1)
    assert result.noise_floor > 0.1  # the references of the batches differ: the floor measures it


def test_distances_are_in_the_policys_normalised_action_units():
    """The same policy with actions 10x wider in real units: the same sensitivity (it is measured as the
    policy normalises actions), while the real-unit change is 10x larger."""
    bands = frequency_bands(SETTINGS, 1000.0)
    regions = [(b.rows, slice(None)) for b in bands]
    values = []
    for std in (0.5, 5.0):
        predictor = ChunkPredictor(RowPolicy(), *pipelines(action_std=std))
        assert predictor.normalisation.startswith("MEAN_STD")
        values.append(occlusion_sensitivity(predictor, observation(), KEY, regions, torch.zeros(3, H, W)).values)
    # relative for the real sensitivities, an absolute floor for the untouched bands' rounding
    np.testing.assert_allclose(values[0], values[1], rtol=1e-6, atol=ROUNDING)
    assert values[0].max() > 1e3 * ROUNDING
    pre, post = pipelines(action_std=5.0)
    policy = RowPolicy()
    obs = observation()
    occluded = dict(obs, **{KEY: occlude(obs[KEY][0], [regions[int(np.argmax(values[0]))]], torch.zeros(3, H, W))})
    with torch.inference_mode():
        real = [post(policy.predict_action_chunk(pre(dict(o)))) for o in (obs, occluded)]
    assert float(torch.linalg.vector_norm(real[1] - real[0])) == pytest.approx(5.0 * values[0].max(), rel=1e-5)


def test_occlude_fills_every_observation_step():
    image = torch.rand(2, 3, H, W)  # a policy looking at two observation steps
    fill = torch.full((3, H, W), 0.5)
    out = occlude(image, [(ROWS, COLS), (slice(0, 2), slice(None))], fill)
    assert out.shape == (2, 2, 3, H, W)
    assert torch.all(out[0, :, :, ROWS, COLS] == 0.5) and torch.all(out[1, :, :, 0:2] == 0.5)
    mask = torch.ones(H, W, dtype=torch.bool)
    mask[ROWS, COLS] = False
    assert torch.equal(out[0][..., mask], image[..., mask])


def test_the_analyser_runs_torchs_deterministic_algorithms_and_says_so_then_restores_the_setting():
    predictor = ChunkPredictor(RowPolicy(), *pipelines(action_std=2.0))
    bands = frequency_bands(SETTINGS, 1000.0)
    before = torch.are_deterministic_algorithms_enabled()
    analyser = Analyser(predictor, None, KEY, bands, column_groups(W, 8), torch.zeros(3, H, W), batch_size=4)
    assert analyser.determinism.startswith("deterministic on CPU") and "of the order of the noise floor" in \
        analyser.determinism
    seen = []
    with analyser:
        seen.append(torch.are_deterministic_algorithms_enabled())
        first = analyser.profile(observation()).sensitivity
        again = analyser.profile(observation()).sensitivity
    assert seen == [True] and torch.are_deterministic_algorithms_enabled() == before
    np.testing.assert_array_equal(first, again)  # promised: the same numbers in the same process
    assert analyser.noise_floor <= ROUNDING and analyser.calls == 2 * int(np.ceil(len(bands) / 3))
