"""The shipped configs: the paper's four conditions and full lerobot-record configs parse as LeRobot does."""

from __future__ import annotations

from pathlib import Path

import draccus
import pytest
import yaml

from spectrobot_lerobot import SpectrobotCameraConfig
from spectrobot_lerobot.config import camera_config

CONFIGS = Path(__file__).parents[1] / "configs"
PAPER = {  # name: (sample rate, n_fft, f_max, seconds per image)
    "ref_20k_nfft512": (20_000, 512, 10_000, 2.88),
    "context_20k_nfft64": (20_000, 64, 10_000, 0.36),
    "wide_200k_nfft512": (200_000, 512, 100_000, 0.29),
    "wide_200k_nfft4096": (200_000, 4096, 100_000, 2.30),
}


@pytest.mark.parametrize("name", sorted(PAPER))
def test_condition_camera_files_are_the_papers(name):
    mapping = yaml.safe_load((CONFIGS / "cameras" / f"{name}.yaml").read_text())
    s = camera_config(mapping["tactile"]).spectrogram_settings()
    fs, n_fft, f_max, seconds = PAPER[name]
    assert (s.sample_rate, s.n_fft, s.f_min, s.band_max) == (fs, n_fft, 0, f_max)
    assert round(s.seconds, 2) == seconds


@pytest.mark.parametrize("path", sorted(CONFIGS.glob("record_*.yaml")), ids=lambda p: p.stem)
def test_record_configs_parse_with_lerobots_own_config(path):
    from lerobot.scripts.lerobot_record import RecordConfig

    cfg = draccus.parse(RecordConfig, config_path=path, args=[])
    tactile = cfg.robot.cameras["tactile"]
    assert isinstance(tactile, SpectrobotCameraConfig)
    if cfg.robot.type == "spectrobot_sim_so101":
        assert tactile.source.type == "sim_world" and cfg.robot.sample_rate == tactile.sample_rate
        name = path.stem.removeprefix("record_sim_")
        assert (tactile.sample_rate, tactile.n_fft) == PAPER[name][:2]
    assert cfg.dataset.push_to_hub is False
    encoder = cfg.dataset.rgb_encoder  # lossless tactile video in every shipped recording config
    assert (encoder.vcodec, encoder.crf, encoder.pix_fmt) == ("h264", 0, "yuvj444p")


def _parse_with(script_main_config, args: list[str]):
    """`args` parsed as the stock script parses its command line (LeRobot's parser.wrap, plugins loaded)."""
    import sys

    from lerobot.configs import parser
    from lerobot.utils.import_utils import register_third_party_plugins

    register_third_party_plugins()

    def parse(cfg):
        return cfg

    parse.__annotations__["cfg"] = script_main_config  # what LeRobot's wrap reads to know the config class
    parse = parser.wrap()(parse)

    saved, sys.argv = sys.argv, ["lerobot", *args]
    try:
        return parse()
    finally:
        sys.argv = saved


def test_the_lossless_config_the_commands_name_gives_lossless_video_in_record_and_rollout(tmp_path):
    from lerobot.policies.act.configuration_act import ACTConfig
    from lerobot.rollout.configs import RolloutConfig
    from lerobot.scripts.lerobot_record import RecordConfig

    ACTConfig(device="cpu").save_pretrained(tmp_path)  # rollout reads the policy's config while parsing

    lossless = f"--config_path={CONFIGS / 'lossless.yaml'}"
    camera = "--robot.cameras={tactile: {type: spectrobot, source: {type: sim_world}}}"
    common = ["--robot.type=spectrobot_sim_so101", camera, "--dataset.repo_id=local/x", "--dataset.single_task=t"]
    record = _parse_with(RecordConfig, [lossless, *common, "--teleop.type=spectrobot_sim_expert"])
    rollout = _parse_with(RolloutConfig, [lossless, *common, "--strategy.type=episodic", f"--policy.path={tmp_path}"])
    plain = _parse_with(RecordConfig, [*common, "--teleop.type=spectrobot_sim_expert"])
    for cfg in (record, rollout):
        encoder = cfg.dataset.rgb_encoder
        assert (encoder.vcodec, encoder.crf, encoder.pix_fmt) == ("h264", 0, "yuvj444p")
        assert cfg.dataset.repo_id == "local/x" and isinstance(cfg.robot.cameras["tactile"], SpectrobotCameraConfig)
    assert plain.dataset.rgb_encoder.crf != 0  # without it LeRobot's lossy default: the config is what matters
    shipped = yaml.safe_load((CONFIGS / "lossless.yaml").read_text())["dataset"]["rgb_encoder"]
    for path in CONFIGS.glob("record_*.yaml"):  # the full configs hold the same encoder
        assert yaml.safe_load(path.read_text())["dataset"]["rgb_encoder"] == shipped, path.name
