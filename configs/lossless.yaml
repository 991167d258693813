# Lossless tactile video for lerobot-record and lerobot-rollout: name it first, the other flags after it,
#   lerobot-record --config_path=configs/lossless.yaml --robot.type=... --dataset.repo_id=...
# LeRobot's default AV1 crf 30 moves grey levels (dB) by up to 75; H.264 crf 0 in full-range 4:4:4 keeps
# every one (docs/measured.md, "Storing tactile frames"). preset only changes the speed: crf 0 is lossless at
# every preset. One encoder serves every camera of the dataset.
dataset:
  rgb_encoder: {vcodec: h264, crf: 0, pix_fmt: yuvj444p, preset: ultrafast}
