"""The module LeRobot's plugin discovery imports (it matches the distribution name); see spectrobot_lerobot."""

import spectrobot_lerobot  # noqa: F401  (importing registers the camera type)
