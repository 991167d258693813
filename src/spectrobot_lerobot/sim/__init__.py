"""The simulated SO-101 shake-sort world: robot, teleoperator (scripted expert) and gym env.

Importing this registers `spectrobot_sim_so101`, `spectrobot_sim_expert`, `spectrobot_shake_sort` and the
tactile source `sim_world` (see docs/simulation.md).
"""

from ..sources.base import register_source_type
from .env import ShakeSortEnv, ShakeSortEnvConfig
from .robot import SpectrobotSimSO101, SpectrobotSimSO101Config
from .teleop import SpectrobotSimExpert, SpectrobotSimExpertConfig
from .world import CLASSES, World, get_world
from .world_source import SimWorldSource

register_source_type("sim_world", SimWorldSource)

__all__ = [
    "CLASSES",
    "ShakeSortEnv",
    "ShakeSortEnvConfig",
    "SimWorldSource",
    "SpectrobotSimExpert",
    "SpectrobotSimExpertConfig",
    "SpectrobotSimSO101",
    "SpectrobotSimSO101Config",
    "World",
    "get_world",
]
