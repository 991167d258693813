"""Minimal drawing helpers on top of cv2 (matplotlib is not a dependency of the package).

Images are BGR uint8 arrays; coordinates are pixels, y down.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

FONT = cv2.FONT_HERSHEY_SIMPLEX
BACKGROUND = (255, 255, 255)
INK = (30, 30, 30)
GRID = (215, 215, 215)
ACCENT = (40, 40, 200)  # red in BGR
SECOND = (180, 110, 30)  # blue in BGR


def canvas(width: int, height: int, color: tuple[int, int, int] = BACKGROUND) -> np.ndarray:
    return np.full((height, width, 3), color, dtype=np.uint8)


def text(img: np.ndarray, s: str, x: float, y: float, scale: float = 0.4, color=INK, align: str = "left",
         valign: str = "baseline", thickness: int = 1) -> None:
    """Draw `s` with its anchor at (x, y): align left/center/right, valign baseline/center/top."""
    (w, h), _ = cv2.getTextSize(s, FONT, scale, thickness)
    dx = {"left": 0, "center": -w / 2, "right": -w}[align]
    dy = {"baseline": 0, "center": h / 2, "top": h}[valign]
    cv2.putText(img, s, (round(x + dx), round(y + dy)), FONT, scale, color, thickness, cv2.LINE_AA)


def text_width(s: str, scale: float = 0.4, thickness: int = 1) -> int:
    return cv2.getTextSize(s, FONT, scale, thickness)[0][0]


def nice_ticks(lo: float, hi: float, count: int = 6) -> list[float]:
    """Round-numbered ticks (1, 2, 2.5, 5 x 10^k steps) inside [lo, hi], about `count` of them."""
    if not hi > lo:
        return [lo]
    raw = (hi - lo) / max(count - 1, 1)
    power = 10.0 ** math.floor(math.log10(raw))
    step = next(m * power for m in (1, 2, 2.5, 5, 10) if m * power >= raw)
    first = math.ceil(lo / step - 1e-9) * step
    ticks = []
    v = first
    while v <= hi + 1e-9 * step:
        ticks.append(round(v, 10))
        v += step
    return ticks


def format_hz(f: float) -> str:
    if abs(f) >= 1000:
        k = f / 1000
        return f"{k:g} kHz"
    return f"{f:g} Hz"


def dashed_hline(img: np.ndarray, x0: int, x1: int, y: int, color, dash: int = 6) -> None:
    for x in range(x0, x1, 2 * dash):
        cv2.line(img, (x, y), (min(x + dash, x1), y), color, 1)


def dashed_vline(img: np.ndarray, x: int, y0: int, y1: int, color, dash: int = 6) -> None:
    for y in range(y0, y1, 2 * dash):
        cv2.line(img, (x, y), (x, min(y + dash, y1)), color, 1)


def save_png(path, img: np.ndarray) -> None:
    if not cv2.imwrite(str(path), img):
        raise OSError(f"could not write {path}")
