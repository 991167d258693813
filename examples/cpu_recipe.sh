#!/usr/bin/env bash
# The CPU recipe of docs/results.md: does an ACT policy trained on what the tactile camera records sort the
# boxes by touch? Stock commands only: spectrobot-sim-dataset -> lerobot-train (a reduced ACT) ->
# lerobot-eval (tactile image as recorded, then blanked) -> spectrobot-report. Finds or builds the project's
# virtual environment as scripts/demo.sh does.
#   examples/cpu_recipe.sh [WORKDIR]                       the docs/results.md run (2-core x86 CPU)
#   EPISODES=8 STEPS=50 EVAL_EPISODES=2 examples/cpu_recipe.sh /tmp/r   a smoke run
# Environment: EPISODES (100), JOBS (2: spectrobot-sim-dataset's worker processes), STEPS (3000), SAVE_FREQ
# (1000), BATCH (8), EVAL_EPISODES (40), N_FFT (512: the paper's reference; 64: its short window), ROWS (64:
# the tactile image's frequency rows), COLUMNS (224: its time columns, the newest; 112 at n_fft 512 shows the
# last 1.44 s), TOP (48x64: the top camera, HEIGHTxWIDTH), WORKERS (0: on 2 cores, data workers only compete
# with the model), RESUME (false: true continues WORKDIR/train), EPISODE_S (12, seconds per demonstration), EPISODE_LENGTH
# (360 eval steps), CAMERAS ("tactile top": the cameras the policy sees, of those the dataset records),
# TRAIN_ARGS (more lerobot-train arguments; later ones win), EVAL_ARGS (more lerobot-eval arguments, e.g.
# --policy.n_action_steps=1 --policy.temporal_ensemble_coeff=0.01), CONDITIONS ("tactile blank"; add
# tactile_handover blank_handover with HANDOVER_S, a diagnostic: the expert hands the arm over that long before
# its carry).
# Eval episodes are held out: lerobot-eval's default seed (1000) plays env episodes 1000.., the dataset holds
# episodes 0..EPISODES-1.
# The box always starts at the same pose (--box_spread=0): the claim under test is the tactile -> bin
# decision, not visual grasping, and a CPU budget does not buy both.
# The policy: ACT with a 20-action chunk (0.67 s), each chunk played whole (n_action_steps 20: a replan
# every 0.67 s): with LeRobot's default 100, ACT does not learn the shake in this budget
# (benchmarks/bench_chunk_length.py); replanning every 10 steps sorted 34/80 held-out boxes where playing
# the chunk whole sorts 50/80, the same trained weights (docs/results.md, stop 26).
# One frame of joint positions tells where the arm is in the demonstrator's fixed timeline (the wrist roll
# is its clock, the shake's circle its phase), so each replan continues the motion; no VAE (its KL collapses
# on these demonstrations). Images only as large as the decision needs: tactile 64 x 224 (rows x time
# columns: the full 2.87 s of the reference window), top camera 48 x 64. The top camera stays although the box
# always starts at the same pose: without it the policy never leaves home (CAMERAS=tactile: 0/40 lifted), as
# the arm at home looks the same before the reach and after the return; only the scene tells them apart. (A
# demonstrator that rests rolled lets a tactile-only policy do the motion, but it sorts at chance, and the
# two-camera policy on it sorts worse: docs/results.md, stop 24.) 32 rows instead of 64 train twice as fast
# and sort at chance (stop 27).
# Live, at 30 fps: `TORCHINDUCTOR_FREEZING=1 lerobot-rollout ... --use_torch_compile=true` (weights frozen for
# oneDNN: 2x faster than eager here), with one warm-up episode, since the first policy tick compiles
# (benchmarks/bench_realtime.py POLICY DATASET --compile measures it; docs/results.md, stop 27).
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/../scripts/env.sh"
cd "$ROOT"
WORK="${1:-outputs/cpu_recipe}"
EPISODES="${EPISODES:-100}" JOBS="${JOBS:-2}" STEPS="${STEPS:-3000}" SAVE_FREQ="${SAVE_FREQ:-1000}"
EVAL_EPISODES="${EVAL_EPISODES:-40}" N_FFT="${N_FFT:-512}" WORKERS="${WORKERS:-0}" RESUME="${RESUME:-false}"
BATCH="${BATCH:-8}" ROWS="${ROWS:-64}" COLUMNS="${COLUMNS:-224}" TOP="${TOP:-48x64}"
TOP_HEIGHT="${TOP%x*}" TOP_WIDTH="${TOP#*x}"
EPISODE_S="${EPISODE_S:-12}" EPISODE_LENGTH="${EPISODE_LENGTH:-360}" HANDOVER_S="${HANDOVER_S:-0.5}"
read -r -a TRAIN_ARGS <<< "${TRAIN_ARGS:-}"
read -r -a EVAL_ARGS <<< "${EVAL_ARGS:-}"
read -r -a CONDITIONS <<< "${CONDITIONS:-tactile blank}"
read -r -a CAMERAS <<< "${CAMERAS:-tactile top}"
LOG_FREQ=$(( STEPS / 50 > 0 ? STEPS / 50 : 1 ))
export HF_HUB_OFFLINE="${HF_HUB_OFFLINE:-1}" HF_HOME="${HF_HOME:-$WORK/hf}"
TACTILE="{height: $ROWS, width: $COLUMNS, n_fft: $N_FFT}"
mkdir -p "$WORK"
stage() { echo "spectrobot: $(date +%T) $*" >&2; }
# experiment tracking off: LeRobot 0.6 names it wandb, 0.7 trackio (on by default there); read from the
# installed version, as importing LeRobot's train config to look costs 5-12 s
LEROBOT_VERSION="$(python -c 'from importlib.metadata import version; print(version("lerobot"))')"
TRACKING_OFF=--trackio.enable=false
[[ "$LEROBOT_VERSION" == 0.6.* ]] && TRACKING_OFF=--wandb.enable=false

# 1. expert demonstrations, written in simulated time (the same features lerobot-record writes)
stage "LeRobot $LEROBOT_VERSION; dataset: $EPISODES episodes -> $WORK/dataset"
[ -f "$WORK/dataset/meta/info.json" ] || \
  spectrobot-sim-dataset --root="$WORK/dataset" --episodes="$EPISODES" --jobs="$JOBS" --episode_time_s="$EPISODE_S" \
    --camera="$TACTILE" --box_spread=0 --top_height="$TOP_HEIGHT" --top_width="$TOP_WIDTH" --progress=false

# 2. a reduced ACT, on the joint positions and the cameras named in CAMERAS (shapes as recorded)
FEATURES="$(python - "$WORK/dataset/meta/info.json" "${CAMERAS[@]}" <<'PY'
import json, sys
features = json.load(open(sys.argv[1]))["features"]
def feature(key, kind):
    if key not in features:
        raise SystemExit(f"CAMERAS: the dataset has no {key} (its cameras: "
                         f"{sorted(k.split('.')[-1] for k in features if k.startswith('observation.images.'))})")
    shape = features[key]["shape"]
    return {"type": kind, "shape": shape if kind == "STATE" else [shape[2], shape[0], shape[1]]}
chosen = {"observation.state": feature("observation.state", "STATE")}
chosen |= {f"observation.images.{name}": feature(f"observation.images.{name}", "VISUAL") for name in sys.argv[2:]}
print(json.dumps(chosen))
PY
)"
ACT=(--policy.type=act --policy.input_features="$FEATURES" --policy.device=cpu --policy.pretrained_backbone_weights=null --policy.push_to_hub=false
     --policy.dim_model=256 --policy.dim_feedforward=1024 --policy.n_encoder_layers=2 --policy.use_vae=false
     --policy.chunk_size=20 --policy.n_action_steps=20
     --policy.optimizer_lr=1e-4 --policy.optimizer_lr_backbone=1e-4)
stage "train: $STEPS steps -> $WORK/train"
if [ "$RESUME" = true ]; then
  lerobot-train --config_path="$WORK/train/checkpoints/last/pretrained_model/train_config.json" --resume=true
else
  lerobot-train --dataset.repo_id=local/shake_sort --dataset.root="$WORK/dataset" "${ACT[@]}" \
    --steps="$STEPS" --batch_size="$BATCH" --num_workers="$WORKERS" --log_freq="$LOG_FREQ" --save_freq="$SAVE_FREQ" \
    "$TRACKING_OFF" --output_dir="$WORK/train" "${TRAIN_ARGS[@]}"
fi
POLICY="$WORK/train/checkpoints/last/pretrained_model"

# 3. evaluate held-out episodes: the tactile image as trained, then blanked (the paper's ablation, same policy)
ENV=(--env.type=spectrobot_shake_sort --env.top_height="$TOP_HEIGHT" --env.top_width="$TOP_WIDTH" --env.box_spread=0
     --env.episode_length="$EPISODE_LENGTH")
for CONDITION in "${CONDITIONS[@]}"; do
  SETTINGS="$TACTILE" EXTRA=()
  [[ "$CONDITION" == blank* ]] && SETTINGS="{height: $ROWS, width: $COLUMNS, n_fft: $N_FFT, blank: true}"
  [[ "$CONDITION" == *_handover ]] && EXTRA=(--env.handover_s="$HANDOVER_S")
  stage "eval $CONDITION: $EVAL_EPISODES held-out episodes -> $WORK/eval/$CONDITION"
  lerobot-eval --policy.path="$POLICY" --policy.device=cpu "${ENV[@]}" --env.tactile="$SETTINGS" "${EXTRA[@]}" \
    --env.labels_path="$WORK/eval/$CONDITION/spectrobot_episodes.jsonl" \
    --eval.n_episodes="$EVAL_EPISODES" --eval.batch_size=1 --output_dir="$WORK/eval/$CONDITION" "${EVAL_ARGS[@]}"
done

# 4. success rates with Wilson intervals, per class, confusion matrices (report.json, report.png)
stage "report -> $WORK/report"
spectrobot-report --paths="[$WORK/eval]" --out="$WORK/report"
