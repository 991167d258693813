"""Analyses of trained policies over the tactile image (spectrobot-saliency): which frequency rows the
policy's actions depend on (occlusion) and look at (ACT's attention).

bands.py      the image's frequency axis: rows <-> Hz, frequency bands, time-frequency patches (numpy only)
predictor.py  a policy run as lerobot-eval runs it, returning its action chunk in normalised units
occlusion.py  occluded copies of an observation and the change of the action chunk they cause
attention.py  ACT's cross-attention from the action queries onto the tactile tokens, read by forward hooks
analyser.py   one set-up (policy, occluder, bands, patches) applied to frames: band profiles and maps
summary.py    per-episode and per-class profiles with their spread
plots.py      matplotlib figures with the frequency axis in Hz
"""
