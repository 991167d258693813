#!/usr/bin/env bash
# The whole stock LeRobot loop on the simulated shake-sort world, with LeRobot's own console scripts:
# lerobot-record -> lerobot-train (ACT) -> lerobot-rollout -> lerobot-eval. No hardware, no LeRobot change.
#   examples/sim_workflow.sh [WORKDIR]          (defaults: outputs/sim, a real-size run: the README's commands)
#   EPISODES=2 STEPS=3 ROLLOUT_EPISODES=1 EVAL_EPISODES=1 examples/sim_workflow.sh /tmp/w   (a smoke run)
# Run it with the project's venv on PATH (scripts/env.sh does that) and offline: HF_HUB_OFFLINE=1.
set -euo pipefail
WORK="${1:-outputs/sim}"
EPISODES="${EPISODES:-40}" STEPS="${STEPS:-100000}" BATCH="${BATCH:-8}"
ROLLOUT_EPISODES="${ROLLOUT_EPISODES:-4}" ROLLOUT_S="${ROLLOUT_S:-13}"
EVAL_EPISODES="${EVAL_EPISODES:-20}" EVAL_STEPS="${EVAL_STEPS:-420}"
CHUNK="${CHUNK:-30}" N_ACTION_STEPS="${N_ACTION_STEPS:-10}" DEVICE="${DEVICE:-cpu}"
TACTILE="{tactile: {type: spectrobot, source: {type: sim_world}}}"
# lossless tactile video (README, "Storing tactile frames"): LeRobot's default AV1 moves grey levels, i.e. dB
LOSSLESS=(--dataset.rgb_encoder.vcodec=h264 --dataset.rgb_encoder.crf=0 --dataset.rgb_encoder.pix_fmt=yuvj444p
          --dataset.rgb_encoder.preset=ultrafast)
mkdir -p "$WORK"
# experiment tracking off: LeRobot 0.6 names it wandb, 0.7 trackio (on by default there); read from the
# installed version, as importing LeRobot's train config to look costs 5-12 s
TRACKING_OFF="$(python -c 'from importlib.metadata import version
print("--wandb.enable=false" if version("lerobot").startswith("0.6.") else "--trackio.enable=false")')"
export HF_HUB_OFFLINE="${HF_HUB_OFFLINE:-1}" HF_HOME="${HF_HOME:-$WORK/hf}"

# 1. record demonstrations of the scripted expert (one box per episode; labels for spectrobot-report)
lerobot-record --robot.type=spectrobot_sim_so101 --robot.cameras="$TACTILE" \
  --robot.labels_path="$WORK/record_labels.jsonl" --teleop.type=spectrobot_sim_expert \
  --dataset.repo_id=local/shake_sort --dataset.root="$WORK/dataset" --dataset.push_to_hub=false \
  --dataset.single_task="Pick up the box, shake it, and put it in the bin for its content" \
  --dataset.num_episodes="$EPISODES" --dataset.episode_time_s=13 --dataset.reset_time_s=1 \
  --dataset.fps=30 "${LOSSLESS[@]}" --play_sounds=false

# 2. train ACT on it (no backbone download offline)
lerobot-train --dataset.repo_id=local/shake_sort --dataset.root="$WORK/dataset" --policy.type=act \
  --policy.device="$DEVICE" --policy.pretrained_backbone_weights=null --policy.push_to_hub=false \
  --policy.chunk_size="$CHUNK" --policy.n_action_steps="$N_ACTION_STEPS" --steps="$STEPS" --batch_size="$BATCH" \
  --save_freq="$STEPS" --num_workers=0 "$TRACKING_OFF" --output_dir="$WORK/train"
POLICY="$WORK/train/checkpoints/last/pretrained_model"

# 3. roll it out on the (simulated) robot, recording what it does
lerobot-rollout --strategy.type=episodic --robot.type=spectrobot_sim_so101 --robot.cameras="$TACTILE" \
  --robot.labels_path="$WORK/rollout/spectrobot_episodes.jsonl" --policy.path="$POLICY" \
  --policy.device="$DEVICE" --dataset.repo_id=local/rollout_shake_sort --dataset.root="$WORK/rollout_dataset" \
  --dataset.push_to_hub=false --dataset.single_task="Pick up the box, shake it, and put it in the bin" \
  --dataset.num_episodes="$ROLLOUT_EPISODES" --dataset.episode_time_s="$ROLLOUT_S" --dataset.reset_time_s=0 \
  "${LOSSLESS[@]}" --play_sounds=false

# 4. evaluate it in the gym env (success metrics in eval_info.json, labels for spectrobot-report)
lerobot-eval --env.type=spectrobot_shake_sort --env.episode_length="$EVAL_STEPS" \
  --env.labels_path="$WORK/eval/spectrobot_episodes.jsonl" --policy.path="$POLICY" \
  --policy.device="$DEVICE" --eval.n_episodes="$EVAL_EPISODES" --eval.batch_size=1 --output_dir="$WORK/eval"
