"""The simulated SO-101 shake-sort world: robot, teleoperator (scripted expert) and gym env.

Importing this registers `spectrobot_sim_so101`, `spectrobot_sim_expert` and the tactile source
`sim_world`; the env `spectrobot_shake_sort` registers when `sim.env` is imported, which LeRobot's plugin
discovery does through the `lerobot_camera_spectrobot` shim (it pulls in gymnasium and LeRobot's env
machinery, 3 s, which the package's own tools don't need). See docs/simulation.md.
"""

from .robot import SpectrobotSimSO101, SpectrobotSimSO101Config
from .teleop import SpectrobotSimExpert, SpectrobotSimExpertConfig
from .world import CLASSES, World, get_world
from .world_source import SimWorldSource, SimWorldSourceConfig  # registers source type sim_world

__all__ = [
    "CLASSES",
    "SimWorldSource",
    "SimWorldSourceConfig",
    "SpectrobotSimExpert",
    "SpectrobotSimExpertConfig",
    "SpectrobotSimSO101",
    "SpectrobotSimSO101Config",
    "World",
    "get_world",
]
