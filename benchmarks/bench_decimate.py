"""The decimation filter's measured response: passband flatness, the transition and the alias rejection.

Tones of unit amplitude, each a few thousand output samples long, go through the streaming `decimate`
(the camera's code path) at `--rate` by `--factor`; the printed gain is the output tone's RMS over the input's,
past the filter's settling. It prints the worst passband deviation up to `PASSBAND` x the new Nyquist
frequency, the -3 and -6 dB frequencies, and the weakest rejection of every tone at or above the new
Nyquist frequency (those alias into the picture) on a `--step` grid up to the input's Nyquist frequency.
Run: .venv/bin/python benchmarks/bench_decimate.py [--rate 200000] [--factor 10] [--step 500]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from spectrobot_lerobot.dsp.decimate import PASSBAND, STOPBAND_DB, decimate, lowpass


def gain_db(f: np.ndarray, rate: float, factor: int, seconds: float) -> np.ndarray:
    """Gain of each tone frequency in `f` (Hz), all tones decimated as the channels of one stream."""
    t = np.arange(int(seconds * rate)) / rate
    x = np.sin(2 * np.pi * np.outer(t, f) + 0.3)  # (samples, tones): every tone one channel
    y, _ = decimate(x, factor)
    settle = len(lowpass(factor)) // factor + 1
    rms = np.sqrt(np.mean(y[settle:] ** 2, axis=0))
    return 20 * np.log10(np.sqrt(2) * rms + 1e-30)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rate", type=float, default=200_000.0)
    ap.add_argument("--factor", type=int, default=10)
    ap.add_argument("--step", type=float, default=500.0, help="tone grid spacing, Hz")
    ap.add_argument("--seconds", type=float, default=0.5)
    args = ap.parse_args()
    nyq_out = args.rate / args.factor / 2
    t0 = time.perf_counter()
    band = np.arange(args.step, PASSBAND * nyq_out + 1e-9, args.step / 5)
    transition = np.arange(PASSBAND * nyq_out, nyq_out, 10.0)
    alias = np.arange(nyq_out, args.rate / 2, args.step)
    g_band, g_tr, g_alias = (gain_db(f, args.rate, args.factor, args.seconds) for f in (band, transition, alias))
    worst = int(np.argmax(g_alias))
    print(f"decimate {args.rate:g} S/s by {args.factor} -> {args.rate / args.factor:g} S/s "
          f"({len(lowpass(args.factor))} taps, design: {STOPBAND_DB:g} dB stopband, passband {PASSBAND:g} x Nyquist)")
    print(f"passband {band[0]:g}-{band[-1]:g} Hz ({len(band)} tones): max |deviation| {np.abs(g_band).max():.4f} dB")
    for level in (-0.1, -3.0, -6.0):
        below = transition[g_tr < level]
        print(f"{level:g} dB at {below[0]:.0f} Hz" if len(below) else f"{level:g} dB: not reached below {nyq_out:g} Hz")
    print(f"aliasing tones {alias[0]:g}-{alias[-1]:g} Hz ({len(alias)} tones): weakest rejection "
          f"{-g_alias[worst]:.1f} dB (at {alias[worst]:g} Hz); median {-np.median(g_alias):.1f} dB")
    print(f"({time.perf_counter() - t0:.1f} s)")


if __name__ == "__main__":
    main()
