#!/usr/bin/env bash
# The CPU recipe of docs/results.md: does an ACT policy trained on what the tactile camera records sort the
# boxes by touch? Stock commands only: spectrobot-sim-dataset -> lerobot-train (a reduced ACT) ->
# lerobot-eval (tactile image as recorded, then blanked) -> spectrobot-report.
#   examples/cpu_recipe.sh [WORKDIR]                       the docs/results.md run (2-core CPU: hours)
#   EPISODES=8 STEPS=50 EVAL_EPISODES=2 examples/cpu_recipe.sh /tmp/r   a smoke run
# Environment: EPISODES (100), STEPS (20000), SAVE_FREQ (5000), EVAL_EPISODES (40), N_FFT (512: the paper's
# reference; 64: its short window), WORKERS (2), RESUME (false: true continues WORKDIR/train), EPISODE_S (13,
# seconds per demonstration), EPISODE_LENGTH (420 eval steps), TRAIN_ARGS (more lerobot-train arguments;
# later ones win, e.g. a smaller model for a smoke run), HANDOVER_S (empty: off; 0.5 for docs/results.md: also
# evaluate with the expert handing the arm over that long before its carry, tactile and blanked).
# Eval episodes are held out: lerobot-eval --seed=2000 with --env.seed_base=1000 plays episodes 1000.., while
# the dataset holds episodes 0..EPISODES-1 (the default seed would replay those).
# The box always starts at the same pose (--box_spread=0): the claim under test is the tactile -> bin
# decision, not visual grasping, and a CPU budget does not buy both. Images: tactile 112 x 224 (height x
# width), top camera 48 x 64.
set -euo pipefail
WORK="${1:-outputs/cpu_recipe}"
EPISODES="${EPISODES:-100}" STEPS="${STEPS:-20000}" SAVE_FREQ="${SAVE_FREQ:-5000}"
EVAL_EPISODES="${EVAL_EPISODES:-40}" N_FFT="${N_FFT:-512}" WORKERS="${WORKERS:-2}" RESUME="${RESUME:-false}"
EPISODE_S="${EPISODE_S:-13}" EPISODE_LENGTH="${EPISODE_LENGTH:-420}" HANDOVER_S="${HANDOVER_S:-}"
read -r -a TRAIN_ARGS <<< "${TRAIN_ARGS:-}"
export HF_HUB_OFFLINE="${HF_HUB_OFFLINE:-1}" HF_HOME="${HF_HOME:-$WORK/hf}"
TACTILE="{height: 112, n_fft: $N_FFT}"
WORLD=(--box_spread=0 --top_height=48 --top_width=64)
mkdir -p "$WORK"

# 1. expert demonstrations, written in simulated time (the same features lerobot-record writes)
[ -f "$WORK/dataset/meta/info.json" ] || \
  spectrobot-sim-dataset --root="$WORK/dataset" --episodes="$EPISODES" --episode_time_s="$EPISODE_S" --camera="$TACTILE" \
    "${WORLD[@]}" --progress=false

# 2. a reduced ACT (about 0.45 s/step on 2 cores, alone)
ACT=(--policy.type=act --policy.device=cpu --policy.pretrained_backbone_weights=null --policy.push_to_hub=false
     --policy.dim_model=256 --policy.dim_feedforward=1024 --policy.n_encoder_layers=2
     --policy.n_vae_encoder_layers=2 --policy.chunk_size=30 --policy.n_action_steps=10
     --policy.optimizer_lr=1e-4 --policy.optimizer_lr_backbone=1e-4)
if [ "$RESUME" = true ]; then
  lerobot-train --config_path="$WORK/train/checkpoints/last/pretrained_model/train_config.json" --resume=true
else
  lerobot-train --dataset.repo_id=local/shake_sort --dataset.root="$WORK/dataset" "${ACT[@]}" \
    --steps="$STEPS" --batch_size=8 --num_workers="$WORKERS" --log_freq=100 --save_freq="$SAVE_FREQ" \
    --wandb.enable=false --output_dir="$WORK/train" "${TRAIN_ARGS[@]}"
fi
POLICY="$WORK/train/checkpoints/last/pretrained_model"

# 3. evaluate: the tactile image as trained, then blanked (the paper's ablation, same policy)
ENV=(--env.type=spectrobot_shake_sort --env.top_height=48 --env.top_width=64 --env.box_spread=0
     --env.episode_length="$EPISODE_LENGTH" --seed=2000 --env.seed_base=1000)
CONDITIONS=(tactile blank)
[ -n "$HANDOVER_S" ] && CONDITIONS+=(tactile_handover blank_handover)
for CONDITION in "${CONDITIONS[@]}"; do
  SETTINGS="$TACTILE" EXTRA=()
  [[ "$CONDITION" == blank* ]] && SETTINGS="{height: 112, n_fft: $N_FFT, blank: true}"
  [[ "$CONDITION" == *_handover ]] && EXTRA=(--env.handover_s="$HANDOVER_S")
  lerobot-eval --policy.path="$POLICY" --policy.device=cpu "${ENV[@]}" --env.tactile="$SETTINGS" "${EXTRA[@]}" \
    --env.labels_path="$WORK/eval/$CONDITION/spectrobot_episodes.jsonl" \
    --eval.n_episodes="$EVAL_EPISODES" --eval.batch_size=1 --output_dir="$WORK/eval/$CONDITION"
done

# 4. success rates with Wilson intervals, per class, confusion matrices (report.json, report.png)
spectrobot-report "$WORK/eval" --out "$WORK/report"
