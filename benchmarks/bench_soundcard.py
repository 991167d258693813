"""CPU cost of spectrobot-listen's signal chain (band-pass, shift or division, decimation, resampling) per
second of sound.

    .venv/bin/python benchmarks/bench_soundcard.py

Prints, for each condition, the CPU seconds one second of source signal costs when it arrives in 30 blocks
(the source's block size at 30 fps). Pure numerics: no device is opened.
"""

from __future__ import annotations

import time

import numpy as np

from spectrobot_lerobot.dsp.sonify import Sonifier

CONDITIONS = [  # rate_in, rate_out, band, shift, divide
    (48_000, 48_000, (100.0, 20_000.0), 0.0, 1),
    (20_000, 44_100, (0.0, 10_000.0), 0.0, 1),
    (192_000, 48_000, (25_000.0, 45_000.0), 24_000.0, 1),
    (200_000, 48_000, (25_000.0, 45_000.0), 24_000.0, 1),
    (200_000, 48_000, (0.0, 20_000.0), 0.0, 1),
    (200_000, 48_000, (20_000.0, 100_000.0), 0.0, 5),
]


def main() -> None:
    print(f"{'source':>10} {'output':>8} {'band Hz':>14} {'shift':>7} {'divide':>6} {'decim':>5} {'FIR taps':>8} "
          f"{'CPU s / s':>10}")
    for rate_in, rate_out, band, shift, divide in CONDITIONS:
        son = Sonifier(rate_in, rate_out, band, shift, divide=divide)
        x = np.random.default_rng(0).standard_normal(rate_in * 3)
        blocks = np.array_split(x, 90)
        son.process(blocks[0])  # warm caches
        t0 = time.process_time()
        for block in blocks[1:]:
            son.process(block)
        cpu = (time.process_time() - t0) / (len(x) / rate_in)
        taps = len(son._resampler.taps) if son._resampler.up != son._resampler.down else 0
        print(f"{rate_in:>10} {rate_out:>8} {band[0]:>6g}-{band[1]:<7g} {shift:>7g} {divide:>6} {son.decimation:>5} "
              f"{taps:>8} {cpu:>10.4f}")


if __name__ == "__main__":
    main()
