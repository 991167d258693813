# lerobot-record --config_path=configs/record_sim_wide_200k_nfft512.yaml
# The simulated SO-101 shake-sort task with the scripted expert; tactile camera: 0-100 kHz at 200 kS/s, n_FFT 512: 0.29 s per image.
# Four episodes cover the four box contents.
robot:
  type: spectrobot_sim_so101
  sample_rate: 200000
  cameras:
    tactile: {type: spectrobot, source: {type: sim_world, sample_rate: 200000}, n_fft: 512, f_min: 0, f_max: 100000}
teleop:
  type: spectrobot_sim_expert
dataset:
  repo_id: local/shake_sort
  root: outputs/shake_sort/dataset
  single_task: "Pick up the box, shake it, and put it in the bin for its content"
  fps: 30
  num_episodes: 4
  episode_time_s: 13
  reset_time_s: 1
  push_to_hub: false
  # lossless tactile video (LeRobot's default AV1 crf 30 moves grey levels by up to 75): H.264 crf 0 in
  # full-range 4:4:4 keeps every grey level; one encoder serves every camera (docs/measured.md: Storing tactile frames)
  rgb_encoder: {vcodec: h264, crf: 0, pix_fmt: yuvj444p, preset: ultrafast}
play_sounds: false
