# 0-100 kHz at 200 kS/s, n_FFT 512: 0.29 s per image
# --robot.cameras="$(grep -v '^#' configs/cameras/wide_200k_nfft512.yaml)" (simulated sensor; add source: ... for hardware)
{tactile: {type: spectrobot, sample_rate: 200000, n_fft: 512, f_min: 0, f_max: 100000}}
