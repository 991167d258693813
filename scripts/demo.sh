#!/usr/bin/env bash
# The main job on the simulated default (no hardware): set up (or reuse) .venv, then stream the simulated
# tactile camera and write outputs/stream/frames.png plus printed frame statistics.
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
cd "$ROOT"
exec "$VENV/bin/python" examples/stream_simulated.py --seconds 4 --out outputs/stream "$@"
