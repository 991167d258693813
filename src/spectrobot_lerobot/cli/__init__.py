"""The researcher's console scripts: spectrobot-find, -view, -calibrate, -report (README: The researcher's toolkit)."""
