# 0-10 kHz at 20 kS/s, n_FFT 64: 0.36 s per image (short temporal context)
# --robot.cameras="$(grep -v '^#' configs/cameras/context_20k_nfft64.yaml)" (the simulated sensor; for hardware give the source: {type: opendaq, ...})
{tactile: {type: spectrobot, source: {type: simulated, sample_rate: 20000}, n_fft: 64, f_min: 0, f_max: 10000}}
