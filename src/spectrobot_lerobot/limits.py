"""Bounds that more than one layer checks against, defined once. A leaf module (standard library only), so
`dsp/` and `sources/` may both import it without importing each other."""

from __future__ import annotations

#: Samples per second a spectrogram and a source accept: 100 S/s (slower, a 224-column image spans hours)
#: to 10 MS/s (ten times the paper's 200 kS/s; beyond it no backend here can deliver)
MIN_SAMPLE_RATE, MAX_SAMPLE_RATE = 100.0, 10e6
