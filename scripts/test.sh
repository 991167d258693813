#!/usr/bin/env bash
# The test command: set up (or reuse) .venv, then run the whole suite inside a private network namespace.
# Extra arguments go to pytest, e.g. scripts/test.sh tests/dsp -q
set -euo pipefail
export SPECTROBOT_TEST_DEPS=1  # the set-up also brings what the tests drive: PulseAudio, Xvfb, the ARM compiler
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
cd "$ROOT"
export HF_HOME="${HF_HOME:-$(mktemp -d -t spectrobot-hf-XXXXXX)}"
ruff check src tests benchmarks examples
exec "$ROOT/scripts/netns.sh" "$VENV/bin/python" -m pytest "$@"
