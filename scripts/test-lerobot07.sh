#!/usr/bin/env bash
# The four-command loop, live display, the learning guard and the config tests with the whole pytest session
# on LeRobot 0.7.x: the venv's packages with scripts/lerobot07.sh's overlay first on PYTHONPATH. The full
# suite (scripts/test.sh) runs on LeRobot 0.6.1 and runs the stock loop on 0.7.x as well. Extra arguments
# go to pytest.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export SPECTROBOT_TEST_LEROBOT=0.7
exec "$ROOT/scripts/test.sh" tests/e2e/test_stock_loop.py tests/e2e/test_display.py tests/e2e/test_learning_guard.py \
  tests/test_config.py tests/test_config_errors.py "$@"
