"""Pure numerics: the spectrogram definition, its streaming engine and the image step. No I/O, no threads."""

from .image import ColumnImager
from .render import render_spectrogram, spectrogram_psd
from .spectrogram import SpectrogramSettings, settings_problems
from .streaming import StreamingSpectrogram

__all__ = [
    "ColumnImager",
    "SpectrogramSettings",
    "StreamingSpectrogram",
    "render_spectrogram",
    "settings_problems",
    "spectrogram_psd",
]
