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
