"""A trained policy run the way lerobot-eval runs it, returning its whole predicted action chunk in the
units the policy normalises actions in.

lerobot-eval does: observation -> the policy's own preprocessor (rename, batch, device, normalise, and for
VLAs tokenise) -> `select_action` -> the policy's own postprocessor (unnormalise, device). `select_action`
returns one action of a queued chunk; an analysis of what the policy *plans* needs the chunk itself, so
this runs `predict_action_chunk` on a freshly reset policy, sends the chunk through the postprocessor
(the actions lerobot-eval would hand the environment) and normalises those again with the statistics
and mode of the postprocessor's own unnormaliser: distances between chunks are then in the policy's
training units, equal for every joint whatever its range.

Policies that sample (diffusion, flow-matching VLAs) get one fixed noise draw per analysis, the same for
every element of every batch, so a change of the chunk is caused by the occlusion and not by sampling.
"""

from __future__ import annotations

import inspect
from pathlib import Path
from typing import Any

import torch
from lerobot.processor import NormalizerProcessorStep, TransitionKey, UnnormalizerProcessorStep
from lerobot.processor.converters import create_transition
from lerobot.utils.constants import ACTION


def load_policy(path: str | Path, dataset_meta: Any, device: str = "cpu") -> tuple[Any, Any, Any]:
    """(policy, preprocessor, postprocessor) from a `pretrained_model` folder, as lerobot-eval loads them
    (features from the dataset's metadata, as lerobot-train built them)."""
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies.factory import make_policy, make_pre_post_processors

    cfg = PreTrainedConfig.from_pretrained(str(path))
    cfg.pretrained_path = Path(path)
    cfg.device = device
    policy = make_policy(cfg, ds_meta=dataset_meta)
    policy.eval()
    pre, post = make_pre_post_processors(policy_cfg=cfg, pretrained_path=str(path),
                                         preprocessor_overrides={"device_processor": {"device": device}})
    return policy, pre, post


def action_normaliser(postprocessor: Any) -> tuple[NormalizerProcessorStep | None, str]:
    """The inverse of the postprocessor's action unnormaliser (same stats, same mode) and its description;
    None where the policy does not normalise actions."""
    for step in getattr(postprocessor, "steps", []):
        if isinstance(step, UnnormalizerProcessorStep) and ACTION in (step.stats or {}):
            from lerobot.configs.types import FeatureType

            mode = step.norm_map.get(FeatureType.ACTION)
            normaliser = NormalizerProcessorStep(features={ACTION: step.features[ACTION]}, norm_map=step.norm_map,
                                                 stats={ACTION: step.stats[ACTION]}, eps=step.eps)
            return normaliser, f"{getattr(mode, 'value', mode)} with the policy's action statistics"
    return None, "none: the policy's postprocessor does not unnormalise actions, so chunks are compared as output"


def noise_shape(config: Any) -> tuple[int, int] | None:
    """(steps, dims) of the noise a sampling policy starts from, or None for deterministic policies."""
    if hasattr(config, "max_action_dim") and hasattr(config, "chunk_size"):  # pi0, pi05, smolvla
        return int(config.chunk_size), int(config.max_action_dim)
    if hasattr(config, "horizon") and hasattr(config, "noise_scheduler_type"):  # diffusion
        return int(config.horizon), int(config.output_features[ACTION].shape[0])
    return None


class ChunkPredictor:
    """`predict(batch)` -> (B, steps, action_dim) action chunk in the policy's normalised action units.

    `batch` holds what lerobot-eval's `preprocess_observation` gives the preprocessor: images (B, C, H, W)
    float in [0, 1] (or (B, n_obs_steps, C, H, W) where the policy looks at a history), the state, "task".
    """

    def __init__(self, policy: Any, preprocessor: Any, postprocessor: Any, seed: int = 0) -> None:
        self.policy, self.preprocessor, self.postprocessor = policy, preprocessor, postprocessor
        self.normaliser, self.normalisation = action_normaliser(postprocessor)
        self._noise: torch.Tensor | None = None
        shape = noise_shape(policy.config)
        params = inspect.signature(policy.predict_action_chunk).parameters
        takes_noise = "noise" in params or any(p.kind is p.VAR_KEYWORD for p in params.values())
        if shape is not None and takes_noise:
            generator = torch.Generator().manual_seed(seed)
            self._noise = torch.randn((1, *shape), generator=generator)
        self.sampling = "one fixed noise draw for every input" if self._noise is not None else "none (deterministic)"

    @torch.inference_mode()
    def __call__(self, batch: dict[str, Any]) -> torch.Tensor:
        observation = self.preprocessor(dict(batch))
        size = len(batch["task"]) if "task" in batch else next(v for v in batch.values() if torch.is_tensor(v)).shape[0]
        kwargs = {}
        if self._noise is not None:
            device = next(self.policy.parameters()).device
            kwargs["noise"] = self._noise.to(device).expand(size, -1, -1).clone()
        self.policy.reset()  # no queued observations or actions from the previous call
        chunk = self.policy.predict_action_chunk(observation, **kwargs)
        actions = self.postprocessor(chunk)
        if self.normaliser is not None:
            actions = self.normaliser(create_transition(action=actions))[TransitionKey.ACTION]
        return actions.detach().to("cpu", torch.float64)
