"""spectrobot-render: the camera's frames of a plain recording made elsewhere (WAV, FLAC or any audio file
PyAV decodes, or a .npy array with its rate), as a PNG, a video or a frame array.

The frames are made exactly as the live camera makes them (frames.FrameMaker: unit conversion, decimation,
spectrogram, R/G/B channels, blank), one every 1/fps of the recording, each showing every sample up to its
instant.

    spectrobot-render --input=tap.wav --out=tap.png                       # the image at the end
    spectrobot-render --input=run.npy --sample_rate=200000 --camera='{decimate: 10}' --out=run.mp4
    spectrobot-render --input=run.flac --out=frames.npy --channels='[0, 1, 2]'      # (n, h, w, 3) uint8
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from ..config import SpectrobotCameraConfig, camera_config
from ..frames import FrameMaker
from ..sources.simulated import SimulatedSourceConfig
from . import figures
from .common import CliError, parse_config, run_tool

PROG = "spectrobot-render"
OUTPUTS = (".png", ".mp4", ".npy")


@dataclass
class RenderConfig:
    input: Path | None = None  # the recording: an audio file (WAV, FLAC, ...) or a .npy array (n,) or (n, ch)
    sample_rate: float | None = None  # S/s: required for .npy; for audio, checked against the file's
    unit: str | None = None  # the samples' unit (default: FS for audio, V for .npy); volts get the sensitivity
    channels: list[int] = field(default_factory=lambda: [0])  # the file's channels shown (up to three: R, G, B)
    camera: dict[str, Any] = field(default_factory=dict)  # camera settings, as in --robot.cameras (no source)
    out: Path | None = None  # .png (one frame), .mp4 (lossless H.264, every frame) or .npy (every frame)
    at_s: float | None = None  # .png: the frame of this instant of the recording (default: its end)
    figure: bool = False  # .png: with frequency/time axes and a dB colorbar instead of the bare frame
    fps: int | None = None  # frames per second of the recording for .mp4/.npy (default: the camera's)
    progress: bool = True

    def __post_init__(self) -> None:
        if self.input is None or self.out is None:
            raise ValueError("input and out are required: --input=FILE --out=FILE.png|.mp4|.npy")
        if self.out.suffix.lower() not in OUTPUTS:
            raise ValueError(f"out={str(self.out)!r} is invalid: give a .png, .mp4 or .npy file")
        if "source" in self.camera:
            raise ValueError("camera.source is invalid here: the samples come from --input (rate: --sample_rate)")
        if not 1 <= len(self.channels) <= 3:
            raise ValueError(f"channels={self.channels!r} is invalid: give one to three of the file's channels")


def load(path: Path, sample_rate: float | None) -> tuple[np.ndarray, float, str]:
    """(samples (n, channels) float64, rate, unit) of a recording."""
    if not path.is_file():
        raise CliError(f"input={str(path)!r}: no such file")
    if path.suffix.lower() == ".npy":
        data = np.load(path)
        if data.ndim not in (1, 2) or not np.issubdtype(data.dtype, np.number):
            raise CliError(f"input={str(path)!r}: a .npy recording is a numeric array (n,) or (n, channels), "
                           f"got {data.dtype} {data.shape}")
        if sample_rate is None:
            raise CliError("sample_rate is required for a .npy recording (its rate is not in the file)")
        return np.asarray(data, dtype=np.float64).reshape(len(data), -1), float(sample_rate), "V"
    import av

    try:
        with av.open(str(path)) as container:
            stream = container.streams.audio[0]
            rate = float(stream.rate)
            parts = [frame.to_ndarray() for frame in container.decode(stream)]
    except (av.error.FFmpegError, IndexError) as exc:
        raise CliError(f"input={str(path)!r} is not an audio file PyAV can decode: {exc}") from None
    data = np.concatenate([p.reshape(p.shape[0], -1) if p.ndim == 2 else p[None] for p in parts], axis=1).T
    if not np.issubdtype(data.dtype, np.floating):  # integer PCM: to the fraction of full scale
        data = data / float(np.iinfo(data.dtype).max)
    if sample_rate is not None and abs(sample_rate - rate) > 1e-3 * rate:
        raise CliError(f"sample_rate={sample_rate:g} is invalid: {path.name} is sampled at {rate:g} S/s")
    return data.astype(np.float64), rate, "FS"


def frames_at(config: SpectrobotCameraConfig, data: np.ndarray, channels: list[int], unit: str,
              ends: list[int], progress: bool) -> list[np.ndarray]:
    """The camera's frame after each end index (exclusive) of the recording, streaming forward."""
    maker = FrameMaker(config, [unit] * len(channels))
    pushed, out = 0, []
    for end in tqdm(ends, desc="rendering", unit="frame", file=sys.stderr, disable=None if progress else True):
        for plane, c in enumerate(channels):
            maker.push(data[pushed:end, c], pushed, plane)
        pushed = end
        out.append(maker.image())
    return out


def write_video(frames: list[np.ndarray], path: Path, fps: int) -> None:
    import av

    path.parent.mkdir(parents=True, exist_ok=True)
    h, w = frames[0].shape[:2]
    with av.open(str(path), "w") as container:
        stream = container.add_stream("libx264", rate=fps, options={"crf": "0", "preset": "veryfast"})
        stream.width, stream.height, stream.pix_fmt = w, h, "yuvj444p"
        for frame in frames:
            for packet in stream.encode(av.VideoFrame.from_ndarray(frame, format="rgb24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)


def render(cfg: RenderConfig) -> dict[str, Any]:
    assert cfg.input is not None and cfg.out is not None
    data, rate, unit = load(cfg.input, cfg.sample_rate)
    unit = cfg.unit or unit
    bad = [c for c in cfg.channels if not 0 <= c < data.shape[1]]
    if bad:
        raise CliError(f"channels={cfg.channels} is invalid: {cfg.input.name} has channels 0..{data.shape[1] - 1}")
    try:
        base = camera_config(cfg.camera)
        config = replace(base, source=SimulatedSourceConfig(sample_rate=rate), raw_dir=None)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    fps = cfg.fps or config.fps
    n = len(data)
    if cfg.out.suffix.lower() == ".png":
        end = n if cfg.at_s is None else min(n, int(round(cfg.at_s * rate)) + 1)
        if end <= 0:
            raise CliError(f"at_s={cfg.at_s!r} is before the recording starts")
        ends = [end]
    else:
        ends = [min(n, int(round(k / fps * rate))) for k in range(1, int(n / rate * fps) + 1)]
        if not ends:
            raise CliError(f"{cfg.input.name} is shorter than one frame period (1/{fps} s)")
    frames = frames_at(config, data, cfg.channels, unit, ends, cfg.progress)
    cfg.out.parent.mkdir(parents=True, exist_ok=True)
    suffix = cfg.out.suffix.lower()
    if suffix == ".png" and cfg.figure:
        fig = figures.figure(7.5, 4.8, 110)
        figures.show_spectrogram(fig.add_subplot(), frames[-1], config.spectrogram_settings(),
                                 unit if config.unit is None else config.unit,
                                 title=f"{cfg.input.name} at {ends[-1] / rate:.2f} s\n"
                                       f"{figures.settings_line(config.spectrogram_settings())}")
        figures.save(fig, cfg.out)
    elif suffix == ".png":
        from PIL import Image

        Image.fromarray(frames[-1]).save(cfg.out)
    elif suffix == ".npy":
        np.save(cfg.out, np.stack(frames))
    else:
        write_video(frames, cfg.out, fps)
    return {"frames": len(frames), "seconds": n / rate, "sample_rate": rate, "unit": unit}


def main(argv: list[str] | None = None) -> None:
    def body() -> int:
        cfg = parse_config(RenderConfig, argv)
        result = render(cfg)
        print(f"{PROG}: {result['frames']} frame(s) of {cfg.input} ({result['seconds']:.2f} s at "
              f"{result['sample_rate']:g} S/s, in {result['unit']}) -> {cfg.out}")
        return 0

    run_tool(PROG, body)
