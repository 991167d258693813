"""ms per produced frame: StreamingSpectrogram vs a naive full recompute with scipy, in one run.

Each frame feeds 1/fps s of samples per channel and produces every channel's image, as a camera worker
does. The naive baseline recomputes scipy.signal.spectrogram over the whole image history per channel
and applies the same image step. Prints a table; the last line is the 200 kS/s / n_FFT 4096 / 8-channel
ratio. Run: .venv/bin/python benchmarks/bench_spectrogram.py [--frames 300]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import scipy.signal

from spectrobot_lerobot.dsp import SpectrogramSettings, StreamingSpectrogram
from spectrobot_lerobot.dsp.image import ColumnImager

CONDITIONS = [  # (sample rate, n_fft, f_max)
    (20_000.0, 512, None),
    (200_000.0, 512, None),
    (200_000.0, 4096, 100_000.0),
]
FPS = 30


def frame_samples(fs: float) -> int:
    return int(round(fs / FPS))


def bench_engine(s: SpectrogramSettings, channels: int, frames: int, rng: np.random.Generator) -> np.ndarray:
    engine = StreamingSpectrogram(s, channels)
    per = frame_samples(s.sample_rate)
    engine.push(rng.standard_normal((s.history, channels)) * 1e-3)  # full history first: steady state
    blocks = rng.standard_normal((frames, per, channels)) * 1e-3
    times = np.empty(frames)
    for i in range(frames):
        t0 = time.perf_counter()
        engine.push(blocks[i])
        for c in range(channels):
            engine.image(c)
        times[i] = time.perf_counter() - t0
    return times * 1e3


def bench_naive(s: SpectrogramSettings, channels: int, frames: int, rng: np.random.Generator) -> np.ndarray:
    imager = ColumnImager(s)
    per = frame_samples(s.sample_rate)
    ring = rng.standard_normal((channels, s.history)) * 1e-3
    window = ("tukey", s.tukey_alpha) if s.window == "tukey" else s.window
    times = np.empty(frames)
    for i in range(frames):
        new = rng.standard_normal((channels, per)) * 1e-3
        t0 = time.perf_counter()
        ring = np.concatenate((ring[:, per:], new), axis=1)
        for c in range(channels):
            _, _, psd = scipy.signal.spectrogram(ring[c], s.sample_rate, window=window, nperseg=s.n_fft,
                                                 noverlap=s.n_fft // 2, detrend="constant", scaling="density")
            ColumnImager.to_rgb(imager.columns(psd[s.band].T))
        times[i] = time.perf_counter() - t0
    return times * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=300, help="frames timed per case (default 300)")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    print(f"{'condition':<28}{'ch':>3}{'engine med':>12}{'p99':>8}{'naive med':>12}{'p99':>8}{'speed-up':>10}")
    last_ratio = None
    for fs, n_fft, f_max in CONDITIONS:
        s = SpectrogramSettings(sample_rate=fs, n_fft=n_fft, f_max=f_max)
        for channels in (1, 8):
            eng = bench_engine(s, channels, args.frames, rng)
            naive = bench_naive(s, channels, args.frames, rng)
            ratio = np.median(naive) / np.median(eng)
            label = f"{fs / 1e3:g} kS/s n_fft {n_fft} 0-{s.band_max / 1e3:g} kHz"
            print(f"{label:<28}{channels:>3}{np.median(eng):>10.3f}ms{np.percentile(eng, 99):>7.2f}"
                  f"{np.median(naive):>10.2f}ms{np.percentile(naive, 99):>7.1f}{ratio:>9.1f}x", flush=True)
            if (fs, n_fft, channels) == (200_000.0, 4096, 8):
                last_ratio = (np.median(eng), np.median(naive), ratio)
    assert last_ratio is not None
    eng_ms, naive_ms, ratio = last_ratio
    print(f"200 kS/s n_fft 4096 8 ch: engine {eng_ms:.3f} ms/frame, naive {naive_ms:.2f} ms/frame, "
          f"speed-up {ratio:.1f}x")


if __name__ == "__main__":
    main()
