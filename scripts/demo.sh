#!/usr/bin/env bash
# The main job on the simulated default (no hardware): set up (or reuse) .venv, record four simulated
# shake-sort episodes with the stock lerobot-record (lossless tactile video), then write
# outputs/shake_sort/classes.png: one tactile frame per content class, decoded from the recorded dataset's
# video, with its frequency and time axes.
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
cd "$ROOT"
OUT="${1:-outputs/shake_sort}"
rm -rf "$OUT/dataset" "$OUT/labels.jsonl"
mkdir -p "$OUT"
export HF_HOME="${HF_HOME:-$ROOT/outputs/hf}"
lerobot-record --config_path=configs/record_sim_ref_20k_nfft512.yaml \
  --dataset.root="$OUT/dataset" --robot.labels_path="$OUT/labels.jsonl"
test -f "$OUT/dataset/meta/info.json" || { echo "spectrobot: lerobot-record did not write a dataset" >&2; exit 1; }
python examples/shake_sort_classes.py --root "$OUT/dataset" --labels "$OUT/labels.jsonl" --out "$OUT/classes.png" \
  --camera "$(python -c 'import yaml; c = yaml.safe_load(open("configs/record_sim_ref_20k_nfft512.yaml")); print(c["robot"]["cameras"]["tactile"])')"
