# 0-100 kHz at 200 kS/s, n_FFT 512: 0.29 s per image
# --robot.cameras="$(grep -v '^#' configs/cameras/wide_200k_nfft512.yaml)" (the simulated sensor; for hardware give the source: {type: opendaq, ...})
{tactile: {type: spectrobot, source: {type: simulated, sample_rate: 200000}, n_fft: 512, f_min: 0, f_max: 100000}}
