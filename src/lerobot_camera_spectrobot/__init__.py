"""The module LeRobot's plugin discovery imports (it matches the distribution name); see spectrobot_lerobot.

Importing it registers the `spectrobot` camera, the simulated robot and teleoperator, the `sim_world`
source and the `spectrobot_shake_sort` env.
"""

import spectrobot_lerobot  # noqa: F401
import spectrobot_lerobot.sim.env  # noqa: F401
