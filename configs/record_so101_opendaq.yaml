# lerobot-record --config_path=configs/record_so101_opendaq.yaml --robot.port=/dev/ttyACM0 --teleop.port=/dev/ttyACM1
# A real SO-101 (leader/follower) with an IEPE Dragonfly strain sensor on channel AI0 of a Dewesoft IOLITE
# running an openDAQ server: the paper's reference condition (20 kS/s, n_FFT 512, 0-10 kHz).
# Adjust `connection` and `channel` to your device (spectrobot-find) and the dB window to your chain
# (spectrobot-calibrate).
robot:
  type: so101_follower
  port: /dev/ttyACM0
  id: follower
  cameras:
    tactile:
      type: spectrobot
      source: {type: opendaq, connection: "daq.nd://192.168.1.20", channel: AI0, sample_rate: 20000}
      sensor: iepe_dragonfly  # its unit (um/m), sensitivity and dB window; tune with spectrobot-calibrate
      n_fft: 512
      f_max: 10000
    front: {type: opencv, index_or_path: 0, width: 640, height: 480, fps: 30}
teleop:
  type: so101_leader
  port: /dev/ttyACM1
  id: leader
dataset:
  repo_id: local/shake_sort_so101
  single_task: "Pick up the box, shake it, and put it in the bin for its content"
  fps: 30
  num_episodes: 40
  episode_time_s: 20
  reset_time_s: 10
  push_to_hub: false
  # lossless tactile video (LeRobot's default AV1 crf 30 moves grey levels by up to 75): H.264 crf 0 in
  # full-range 4:4:4 keeps every grey level; one encoder serves every camera (docs/measured.md: Storing tactile frames)
  rgb_encoder: {vcodec: h264, crf: 0, pix_fmt: yuvj444p, preset: ultrafast}
play_sounds: false  # no spoken prompts (spd-say)
