"""Parse a README command with the tool's own parser, connecting nothing: `python readme_parse.py TOOL ARGS...`.

For LeRobot's scripts that is draccus on the script's config class after LeRobot's plugin discovery (what
the script does before it touches a device); for lerobot-rollout and lerobot-eval, which load the policy's
checkpoint while parsing, only their `--robot.*` and `--env.*` parts (the robot with its cameras, the env).
For this package's tools it is their `parse_config`.
Exit status 0 when the command parses.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

from lerobot.envs.configs import EnvConfig
from lerobot.robots.config import RobotConfig


@dataclass
class Hardware:
    """The parts of a rollout/eval command that describe the robot (cameras included) and the env."""

    robot: RobotConfig | None = None
    env: EnvConfig | None = None

TOOLS = {"spectrobot-listen": ("listen", "ListenConfig"), "spectrobot-view": ("view", "ViewConfig"),
         "spectrobot-calibrate": ("calibrate", "CalibrateConfig"), "spectrobot-render": ("render", "RenderConfig"),
         "spectrobot-rerender": ("rerender", "RerenderConfig"), "spectrobot-find": ("find", "FindConfig"),
         "spectrobot-sim-dataset": ("sim_dataset", "SimDatasetConfig"),
         "spectrobot-saliency": ("saliency", "SaliencyConfig"), "spectrobot-report": ("report", "ReportConfig")}


def lerobot_config(tool: str):
    if tool == "lerobot-record":
        from lerobot.scripts.lerobot_record import RecordConfig

        return RecordConfig
    if tool in ("lerobot-rollout", "lerobot-eval"):
        return Hardware
    if tool == "lerobot-train":
        from lerobot.configs.train import TrainPipelineConfig

        return TrainPipelineConfig
    return None


def parse(tool: str, args: list[str]) -> object:
    """The config `tool` makes of `args` (raises what the tool's parser raises; KeyError: not a known tool)."""
    cls = lerobot_config(tool)
    if cls is not None:
        import draccus
        from lerobot.utils.import_utils import register_third_party_plugins

        register_third_party_plugins()
        if cls is Hardware:
            args = [a for a in args if a.startswith(("--robot.", "--env."))]
        return draccus.parse(cls, args=args)
    module, name = TOOLS[tool]
    import importlib

    from spectrobot_lerobot.cli.common import parse_config

    config_cls = getattr(importlib.import_module(f"spectrobot_lerobot.cli.{module}"), name)
    return parse_config(config_cls, args)


def main() -> int:
    tool, args = sys.argv[1], sys.argv[2:]
    print(f"{tool}: parsed {type(parse(tool, args)).__name__}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
