"""PSD columns -> 8-bit pixel columns -> RGB image.

Per column: 10*log10(PSD) (floored at `PSD_FLOOR`), band bins area-averaged onto `height` rows in the dB
domain (linear frequency axis, lowest frequency at the bottom), then the fixed window [db_min, db_max]
mapped linearly onto 0..255, clipped, rounded half to even; the image step runs in float32 (1e-5 dB).
Missing data (NaN) is black. No per-frame normalisation, so a vibration gives the same pixel in every
episode.

Only elementwise numpy operations are used, so a column's pixels do not depend on how many columns are
converted at once: the streaming engine and the offline renderer agree byte for byte.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from .spectrogram import SpectrogramSettings

PSD_FLOOR = 1e-30  # unit^2/Hz; keeps log10 finite for exact digital silence (-300 dB, far below any window)


def area_weights(n_bins: int, n_rows: int) -> tuple[np.ndarray, np.ndarray]:
    """Row r (0 = lowest frequency) averages the bins it overlaps on [r, r+1) * n_bins/n_rows, each
    weighted by its overlap: like cv2's INTER_AREA along one axis. Returns (index, weight), (rows, span)."""
    step = n_bins / n_rows
    span = math.ceil(step) + 1
    index = np.zeros((n_rows, span), dtype=np.intp)
    weight = np.zeros((n_rows, span), dtype=np.float64)
    for r in range(n_rows):
        lo, hi = r * step, (r + 1) * step
        first = int(math.floor(lo))
        for j in range(span):
            b = first + j
            if b >= n_bins:
                break
            overlap = min(hi, b + 1) - max(lo, b)
            if overlap > 0:
                index[r, j] = b
                weight[r, j] = overlap / step
    return index, weight


class ColumnImager:
    """Turns band PSD columns into pixel columns for one set of settings."""

    def __init__(self, settings: SpectrogramSettings) -> None:
        self.settings = settings
        n_bins = settings.band.stop - settings.band.start
        index, weight = area_weights(n_bins, settings.height)
        # rows top-first (highest frequency in row 0), and 10*log10 + the dB window folded into the weights:
        # pixel = sum_j log10(psd[index_j]) * weight_j * 10 * 255/(db_max-db_min) - db_min * 255/(db_max-db_min)
        scale = 255.0 / (settings.db_max - settings.db_min)
        self._area = (index[::-1], weight[::-1])  # rows top-first, weights summing to 1 per row
        self._index = np.ascontiguousarray(index[::-1].T)  # (span, height)
        self._weight = np.ascontiguousarray(weight[::-1].T * 10.0 * scale).astype(np.float32)
        self._offset = np.float32(-settings.db_min * scale)

    def columns(self, psd: np.ndarray) -> np.ndarray:
        """Image columns of PSD columns: the dB window mapped to 0..255, bins area-averaged onto the rows.

        Parameters
        ----------
        psd : ndarray, shape (k, bins)
            k PSD columns (unit^2/Hz) over the settings' band; NaN where samples were missing.

        Returns
        -------
        pixels : ndarray, shape (height, k), uint8
            Highest frequency in row 0; a NaN column is 0 (black).
        """
        # float32 from here: a pixel is 0.27 dB in the default window, float32 keeps 1e-5 dB
        logs = np.maximum(psd, PSD_FLOOR).astype(np.float32)
        np.log10(logs, out=logs)
        level = np.full((psd.shape[0], self.settings.height), self._offset, dtype=np.float32)
        for index, weight in zip(self._index, self._weight, strict=True):
            level += weight * logs[:, index]
        np.fmax(level, 0.0, out=level)  # fmax also turns NaN (missing samples) into 0: black
        np.minimum(level, 255.0, out=level)
        np.rint(level, out=level)
        return level.astype(np.uint8).T

    def levels_db(self, psd: np.ndarray) -> np.ndarray:
        """(k, bins) PSD -> (k, height) levels in dB re 1 unit^2/Hz, highest frequency in column 0: what
        `columns` quantises, before the dB window (float64; NaN where samples were missing)."""
        index, weight = self._area
        db = 10.0 * np.log10(np.maximum(psd, PSD_FLOOR))
        return np.einsum("krj,rj->kr", db[:, index], weight)

    @staticmethod
    def to_rgb(gray: np.ndarray) -> np.ndarray:
        """(h, w) -> (h, w, 3): the grey level replicated, as LeRobot expects of a camera (a new array)."""
        return cv2.cvtColor(gray, cv2.COLOR_GRAY2RGB)  # 20x faster than np.repeat for a camera frame
