# 0-10 kHz at 20 kS/s, n_FFT 512: 2.88 s per image (the paper's reference condition)
# --robot.cameras="$(grep -v '^#' configs/cameras/ref_20k_nfft512.yaml)" (the simulated sensor; for hardware give the source: {type: opendaq, ...})
{tactile: {type: spectrobot, source: {type: simulated, sample_rate: 20000}, n_fft: 512, f_min: 0, f_max: 10000}}
