#!/usr/bin/env bash
# The tests that run in the pytest process itself (the config and its errors inside the stock parsers) with
# the whole session on LeRobot 0.7.x: the venv's packages with scripts/lerobot07.sh's overlay first on
# PYTHONPATH. The full suite (scripts/test.sh) runs on LeRobot 0.6.1, and runs the stock loop, live display
# and the learning guard, each a process of its own, on 0.7.x as well. Extra arguments go to pytest.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export SPECTROBOT_TEST_LEROBOT=0.7
exec "$ROOT/scripts/test.sh" tests/test_config.py tests/test_config_errors.py "$@"
