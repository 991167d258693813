"""Streaming spectrogram: new samples in, only the columns they complete are computed, image out.

The state per channel is the unfinished tail of samples and a ring of `width` finished pixel columns.
Columns sit on the hop grid that starts at the first sample ever pushed, as in `render_spectrogram`,
which this engine matches byte for byte. A gap (a jump in `first_index`) is counted, and every column
that would span missing samples is drawn black instead of splicing two signals together.
"""

from __future__ import annotations

import numpy as np

from .image import ColumnImager
from .spectrogram import SpectrogramSettings, column_segments, psd_columns


class StreamingSpectrogram:
    """Incremental spectrogram images for `channels` channels sampled together."""

    def __init__(self, settings: SpectrogramSettings, channels: int = 1) -> None:
        if channels < 1:
            raise ValueError(f"channels={channels!r} is invalid: it must be >= 1")
        self.settings = settings
        self.channels = channels
        self._imager = ColumnImager(settings)
        _ = settings.density_scale  # now: its window imports scipy.signal (~1 s), which must not delay a first frame
        self.reset()

    def reset(self) -> None:
        """Forget everything: black image, a new grid at the next sample pushed."""
        s = self.settings
        # each column is stored twice, at slot p and p + width: the image is then the slice
        # [pos, pos + width), newest column on the right, with no reordering
        self._ring = np.zeros((self.channels, s.height, 2 * s.width), dtype=np.uint8)
        self._pos = 0  # ring slot of the next column (the oldest one shown)
        self._tail = np.empty((self.channels, 0))
        self._tail_start = 0  # grid-relative index of _tail[:, 0]
        self._next_col = 0  # grid column to compute next
        self.origin: int | None = None  # stream index of grid sample 0
        self.lost_samples = 0

    @property
    def columns(self) -> int:
        """Columns of the hop grid completed since the first sample (those a gap blackened included):
        once it reaches `width`, the image shows a full history."""
        return self._next_col

    @property
    def next_index(self) -> int | None:
        """Stream index the next pushed sample is expected to have (None before the first)."""
        if self.origin is None:
            return None
        return self.origin + self._tail_start + self._tail.shape[1]

    def push(self, samples: np.ndarray, first_index: int | None = None) -> int:
        """Add samples and draw every column they complete.

        Parameters
        ----------
        samples : ndarray, shape (n,) for one channel or (n, channels)
            In the source's unit, oldest first; NaN marks a lost sample.
        first_index : int or None
            Stream index of samples[0]; None: right after the previous push. A jump forward is a gap (its
            columns are drawn black), a jump backward is refused.

        Returns
        -------
        columns : int
            The number of new image columns.
        """
        x = np.asarray(samples, dtype=np.float64)
        x = x[:, None] if x.ndim == 1 else x
        if x.ndim != 2 or x.shape[1] != self.channels:
            raise ValueError(f"samples must have shape (n, {self.channels}), got {np.shape(samples)}")
        if self.origin is None:
            self.origin = 0 if first_index is None else int(first_index)
        expected = self.next_index
        if first_index is not None and first_index != expected:
            if first_index < expected:
                raise ValueError(f"samples overlap: first_index={first_index} but {expected} was expected next")
            self._skip(first_index - expected)
        if len(x) == 0:
            return 0
        self._tail = np.concatenate((self._tail, x.T), axis=1) if self._tail.shape[1] else x.T.copy()
        return self._compute()

    def _skip(self, gap: int) -> None:
        """`gap` samples are missing: every column touching them becomes black."""
        s = self.settings
        self.lost_samples += gap
        resume = self._tail_start + self._tail.shape[1] + gap  # grid index of the next real sample
        first_clean = -(-resume // s.hop)  # first column starting at or after it
        self._write_black(first_clean - self._next_col)
        self._next_col = first_clean
        self._tail = np.empty((self.channels, 0))
        self._tail_start = resume

    def _write_black(self, count: int) -> None:
        self._write(np.zeros((self.channels, self.settings.height, min(count, self.settings.width)), np.uint8))

    def _write(self, pixels: np.ndarray) -> None:
        """Append columns (channels, height, count) at the ring's write position, twice (see reset)."""
        w, count = self.settings.width, pixels.shape[2]
        first = min(count, w - self._pos)  # up to the end of the first copy, the rest wraps to slot 0
        for start, part in ((self._pos, pixels[:, :, :first]), (0, pixels[:, :, first:])):
            n = part.shape[2]
            if n:
                self._ring[:, :, start:start + n] = part
                self._ring[:, :, start + w:start + w + n] = part
        self._pos = (self._pos + count) % w

    def _compute(self) -> int:
        s = self.settings
        end = self._tail_start + self._tail.shape[1]
        last = (end - s.n_fft) // s.hop  # newest complete column (may be < _next_col)
        first = max(self._next_col, last - s.width + 1)  # older ones would scroll out unseen
        count = last - first + 1
        if count > 0:
            offset = first * s.hop - self._tail_start
            segs = column_segments(self._tail[:, offset:], s, 0, count).reshape(-1, s.n_fft)
            pixels = self._imager.columns(psd_columns(segs, s))  # (height, channels*count)
            self._write(pixels.reshape(s.height, self.channels, count).transpose(1, 0, 2))
            self._next_col = last + 1
        else:
            count = 0
        # drop what no future column needs: everything before the next unfinished column
        keep_from = min(self._next_col * s.hop - self._tail_start, self._tail.shape[1])
        if keep_from > 0:
            self._tail = self._tail[:, keep_from:]
            self._tail_start += keep_from
        return count

    def gray(self, channel: int = 0) -> np.ndarray:
        """(height, width) uint8, newest column on the right (a view: later pushes change it)."""
        return self._ring[channel, :, self._pos:self._pos + self.settings.width]

    def image(self, channel: int = 0) -> np.ndarray:
        """(height, width, 3) uint8, as a camera frame (a new array: later pushes do not change it)."""
        return ColumnImager.to_rgb(self.gray(channel))
