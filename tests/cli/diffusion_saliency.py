"""Run as a script by tests/cli/test_saliency.py, in a process that can import diffusers (scripts/diffusers.sh's
overlay): `python diffusion_saliency.py DATASET POLICY_OUT SALIENCY_ARGS...` makes a small stock LeRobot
diffusion policy for the dataset, saves it to POLICY_OUT, then runs spectrobot-saliency (its main()) on it."""

from __future__ import annotations

import sys
from pathlib import Path


def make_diffusion_policy(dataset: Path, out: Path) -> None:
    from lerobot.datasets import LeRobotDataset
    from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig
    from lerobot.policies.factory import dataset_to_policy_features, make_policy, make_pre_post_processors

    ds = LeRobotDataset("local/shake_sort", root=dataset)
    # the tactile image and the state: LeRobot's diffusion wants every image input of one shape
    inputs = {k: f for k, f in dataset_to_policy_features(ds.meta.features).items()
              if k in ("observation.state", "observation.images.tactile")}
    cfg = DiffusionConfig(device="cpu", crop_shape=None, down_dims=(16, 32), diffusion_step_embed_dim=16, n_groups=4,
                          num_inference_steps=2, horizon=8, n_action_steps=4, pretrained_backbone_weights=None,
                          spatial_softmax_num_keypoints=8, push_to_hub=False, input_features=inputs)
    policy = make_policy(cfg, ds_meta=ds.meta)
    pre, post = make_pre_post_processors(cfg, dataset_stats=ds.meta.stats)
    for part in (policy, pre, post):
        part.save_pretrained(out)


if __name__ == "__main__":
    from spectrobot_lerobot.cli.saliency import main

    dataset, out = Path(sys.argv[1]), Path(sys.argv[2])
    make_diffusion_policy(dataset, out)
    main([f"--policy.path={out}", f"--dataset.root={dataset}", *sys.argv[3:]])
