# lerobot-record --config_path=configs/record_so101_teensy.yaml --robot.port=/dev/ttyACM0 --teleop.port=/dev/ttyACM1
# A real SO-101 with the low-cost chain: a sensor on ADS8688 input 1, read by a Teensy 4.1 running
# firmware/teensy41_ads8688 on /dev/ttyACM2, +-10.24 V range, 20 kS/s, n_FFT 512, 0-10 kHz.
robot:
  type: so101_follower
  port: /dev/ttyACM0
  id: follower
  cameras:
    tactile:
      type: spectrobot
      source: {type: teensy, port: /dev/ttyACM2, channel: 1, sample_rate: 20000, range: 10.24}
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
