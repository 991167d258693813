"""Audio files written by PyAV for the render tests: packed or planar frames, any channel count up to 4."""

from __future__ import annotations

from pathlib import Path

import av
import numpy as np

LAYOUTS = {1: "mono", 2: "stereo", 3: "2.1", 4: "quad"}


def write_audio(path: Path, x: np.ndarray, rate: int, codec: str = "pcm_s16le", fmt: str = "s16") -> Path:
    """(n, channels) samples in [-1, 1] in 4096-sample frames: packed (s16, flt: interleaved, one plane) or
    planar (s16p, fltp: one plane per channel)."""
    layout = LAYOUTS[x.shape[1]] if x.size else "mono"
    with av.open(str(path), "w") as container:
        stream = container.add_stream(codec, rate=rate, layout=layout)
        for i in range(0, len(x), 4096):
            part = np.clip(x[i:i + 4096], -1, 1)
            pcm = np.round(part * 32767).astype(np.int16) if fmt.startswith("s16") else part.astype(np.float32)
            pcm = np.ascontiguousarray(pcm.T if fmt.endswith("p") else pcm.reshape(1, -1))
            frame = av.AudioFrame.from_ndarray(pcm, format=fmt, layout=layout)
            frame.sample_rate, frame.pts = rate, i
            for packet in stream.encode(frame):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    return path
