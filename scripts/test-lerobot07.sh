#!/usr/bin/env bash
# The LeRobot 0.7 job: build (or reuse) a second virtual environment, .venv-lerobot07, with LeRobot 0.7.x
# and run the tests that drive the stock scripts there: the four-command loop, live display and the
# learning guard. The full suite runs on LeRobot 0.6.1 (scripts/test.sh). Extra arguments go to pytest.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export SPECTROBOT_VENV="${SPECTROBOT_VENV:-$ROOT/.venv-lerobot07}"
# torch as in the main venv: any release LeRobot 0.7 admits works, this one is already known to
export SPECTROBOT_LEROBOT="${SPECTROBOT_LEROBOT:-lerobot>=0.7,<0.8
torch==2.11.0
torchvision==0.26.0}"
exec "$ROOT/scripts/test.sh" tests/e2e/test_stock_loop.py tests/e2e/test_display.py tests/e2e/test_learning_guard.py \
  tests/test_config.py tests/test_config_errors.py "$@"
