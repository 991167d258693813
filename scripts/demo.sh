#!/usr/bin/env bash
# The main job on the simulated default (no hardware): set up (or reuse) .venv, record four simulated
# shake-sort episodes with the stock lerobot-record (lossless tactile video), then write
# outputs/shake_sort/classes.png: one tactile frame per content class, decoded from the recorded dataset's
# video, with its frequency and time axes. It prints what you need (the dataset, the figure, the next
# command); LeRobot's own output (its config dump, loop-timing warnings, progress bars) goes to a log.
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
cd "$ROOT"
OUT="${1:-outputs/shake_sort}"
CONFIG=configs/record_sim_ref_20k_nfft512.yaml
rm -rf "$OUT/dataset" "$OUT/labels.jsonl"
mkdir -p "$OUT"
export HF_HOME="${HF_HOME:-$ROOT/outputs/hf}"
echo "spectrobot: recording 4 simulated shake-sort episodes with lerobot-record --config_path=$CONFIG (about a minute)"
if ! lerobot-record --config_path="$CONFIG" --dataset.root="$OUT/dataset" --robot.labels_path="$OUT/labels.jsonl" \
    >"$OUT/record.log" 2>&1; then
  tail -n 20 "$OUT/record.log" >&2
  echo "spectrobot: lerobot-record failed; its whole output: $OUT/record.log" >&2
  exit 1
fi
test -f "$OUT/dataset/meta/info.json" || { echo "spectrobot: lerobot-record did not write a dataset ($OUT/record.log)" >&2; exit 1; }
echo "dataset: $OUT/dataset (lerobot-record's output: $OUT/record.log)"
python examples/shake_sort_classes.py --root "$OUT/dataset" --labels "$OUT/labels.jsonl" --out "$OUT/classes.png" \
  --camera "$(python -c 'import sys, yaml; print(yaml.safe_load(open(sys.argv[1]))["robot"]["cameras"]["tactile"])' "$CONFIG")"
echo "figure:  $OUT/classes.png (how to read it: README.md, \"What you get\")"
echo "next:    examples/sim_workflow.sh   # record 40 episodes, train ACT, roll out, evaluate (hours on a CPU)"
