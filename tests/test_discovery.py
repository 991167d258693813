"""LeRobot finds the camera through its own plugin discovery, in a fresh interpreter."""

from __future__ import annotations

import subprocess
import sys
import textwrap

SCRIPT = textwrap.dedent("""
    from dataclasses import dataclass
    import draccus
    from lerobot.cameras.utils import make_cameras_from_configs
    from lerobot.robots import so_follower  # noqa: F401  (registers so101_follower, as lerobot-record does)
    from lerobot.robots.config import RobotConfig
    from lerobot.utils.import_utils import register_third_party_plugins
    import sys

    assert "spectrobot_lerobot" not in sys.modules
    register_third_party_plugins()

    @dataclass
    class Cli:
        robot: RobotConfig

    cfg = draccus.parse(Cli, args=["--robot.type=so101_follower", "--robot.port=/dev/null",
                                   "--robot.cameras={tactile: {type: spectrobot, n_fft: 512}}"])
    cams = make_cameras_from_configs(cfg.robot.cameras)
    print(type(cfg.robot).__name__, type(cams["tactile"]).__module__, type(cams["tactile"]).__name__,
          cams["tactile"].config.n_fft)
""")


def test_stock_so101_config_builds_a_spectrobot_camera_from_the_command_line():
    out = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["SOFollowerRobotConfig", "spectrobot_lerobot.camera", "SpectrobotCamera", "512"]
