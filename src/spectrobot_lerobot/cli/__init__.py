"""The researcher's console scripts: spectrobot-find, -view, -calibrate, -report (docs/toolkit.md)."""
