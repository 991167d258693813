#!/usr/bin/env bash
# The test command: set up (or reuse) .venv, then run the whole suite inside a private network namespace.
# Extra arguments go to pytest, e.g. scripts/test.sh tests/dsp -q
#   scripts/test.sh --quick    the inner loop (about a minute): the DSP, the configs, the camera on the
#                              simulated source, the sources and the Teensy codec; no slow test
# A test whose system part is missing is a skip here (its reason in the summary) and a failure with CI=true.
set -euo pipefail
export SPECTROBOT_TEST_DEPS=1  # the set-up also brings what the tests drive: PulseAudio, Xvfb, the ARM compiler
# One thread for torch and BLAS in every process of the session, unless the caller sets it: four streams share
# the cores, and a second OpenMP thread per process mostly spins against them (measured on 2 cores: 932 -> 888
# CPU-s, docs/development.md). OMP_NUM_THREADS=2 scripts/test.sh runs it at two (another reduction order, as
# another CPU's kernels give: the suite passes either way).
export OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}"
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
source "$ROOT/scripts/lerobot07.sh"  # SPECTROBOT_LEROBOT07: LeRobot 0.7 as an overlay, for the tests on both
source "$ROOT/scripts/diffusers.sh"  # SPECTROBOT_DIFFUSERS: diffusers as an overlay, for the diffusion-policy test
if [ "${SPECTROBOT_TEST_LEROBOT:-}" = "0.7" ]; then  # scripts/test-lerobot07.sh: the whole session on 0.7
  [ -n "${SPECTROBOT_LEROBOT07:-}" ] || { echo "spectrobot: no LeRobot 0.7 overlay (see above)" >&2; exit 1; }
  export PYTHONPATH="$SPECTROBOT_LEROBOT07${PYTHONPATH:+:$PYTHONPATH}"
fi
cd "$ROOT"
export HF_HOME="${HF_HOME:-$(mktemp -d -t spectrobot-hf-XXXXXX)}"
QUICK=(tests/dsp tests/sources tests/test_camera.py tests/test_channels.py tests/test_blank.py tests/test_sensors.py
       tests/test_config.py tests/test_configs.py tests/teensy/test_teensy_decoder_fuzz.py tests/test_system_parts.py tests/test_layers.py
       -m "not slow")
ARGS=()
for arg in "$@"; do
  if [ "$arg" = "--quick" ]; then ARGS+=("${QUICK[@]}"); else ARGS+=("$arg"); fi
done
ruff check src tests benchmarks examples
exec "$ROOT/scripts/netns.sh" "$VENV/bin/python" -m pytest ${ARGS[@]+"${ARGS[@]}"}
