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

import dataclasses
import math
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from ..config import MAX_FPS, SpectrobotCameraConfig
from ..errors import CameraConfigError
from ..frames import FrameMaker
from ..limits import MAX_SAMPLE_RATE
from ..replay import push_known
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
        if not isinstance(self.camera, dict):
            raise ValueError(f"camera={self.camera!r} is invalid: give a mapping of camera settings, e.g. "
                             "{n_fft: 64}")
        if "source" in self.camera:
            raise ValueError("camera.source is invalid here: the samples come from --input (rate: --sample_rate)")
        if "channels" in self.camera:
            raise ValueError("camera.channels is invalid here: --channels picks the file's channels")
        if (not isinstance(self.channels, list) or not 1 <= len(self.channels) <= 3
                or any(isinstance(c, bool) or not isinstance(c, int) or c < 0 for c in self.channels)
                or len(set(self.channels)) != len(self.channels)):
            raise ValueError(f"channels={self.channels!r} is invalid: give one to three different channel indices "
                             "of the file (>= 0), e.g. [0] or [0, 1, 2]")
        if self.fps is not None and (isinstance(self.fps, bool) or not isinstance(self.fps, int)
                                     or not 1 <= self.fps <= MAX_FPS):
            raise ValueError(f"fps={self.fps!r} is invalid: allowed 1..{MAX_FPS} frames per second")
        if self.sample_rate is not None and not (isinstance(self.sample_rate, int | float)
                                                 and 0 < self.sample_rate <= MAX_SAMPLE_RATE):
            raise ValueError(f"sample_rate={self.sample_rate!r} is invalid: allowed (0, {MAX_SAMPLE_RATE:g}] S/s")
        if self.at_s is not None and not (isinstance(self.at_s, int | float) and math.isfinite(self.at_s)
                                          and self.at_s >= 0):
            raise ValueError(f"at_s={self.at_s!r} is invalid: give a time >= 0 s within the recording")


@dataclass(kw_only=True)
class RecordingSourceConfig(SimulatedSourceConfig):
    """The recording's rate as the camera config's source (not a registered type: nothing connects to it),
    so that the camera settings are checked against the file, at any rate a file may have."""

    max_rate = MAX_SAMPLE_RATE

    @property
    def type(self) -> str:
        return "recording"


def file_camera(settings: dict[str, Any], rate: float, name: str) -> SpectrobotCameraConfig:
    """The camera config of `settings` on a recording sampled at `rate` (its own Nyquist frequency)."""
    values = dict(settings)
    if values.pop("type", "spectrobot") != "spectrobot":
        raise CliError("camera.type is invalid: only spectrobot")
    known = {f.name for f in dataclasses.fields(SpectrobotCameraConfig)} - {"source", "channels", "raw_dir"}
    unknown = sorted(set(map(str, values)) - known)
    if unknown:
        raise CliError(f"camera: {', '.join(unknown)} unknown; allowed: {', '.join(sorted(known))}")
    try:
        return SpectrobotCameraConfig(source=RecordingSourceConfig(sample_rate=rate), **values)
    except (ValueError, TypeError) as exc:
        problems = "; ".join(exc.problems) if isinstance(exc, CameraConfigError) else str(exc)
        raise CliError(f"{problems} (on {name}, sampled at "
                       f"{rate:g} S/s)") from None


def load(path: Path, sample_rate: float | None) -> tuple[np.ndarray, float, str]:
    """(samples (n, channels) float64, rate, unit) of a recording."""
    if not path.is_file():
        raise CliError(f"input={str(path)!r}: no such file")
    if path.suffix.lower() == ".npy":
        return _load_npy(path, sample_rate)
    data, rate = _load_audio(path)
    if sample_rate is not None and abs(sample_rate - rate) > 1e-3 * rate:
        raise CliError(f"sample_rate={sample_rate:g} is invalid: {path.name} is sampled at {rate:g} S/s")
    return data, rate, "FS"


def _load_npy(path: Path, sample_rate: float | None) -> tuple[np.ndarray, float, str]:
    try:
        data = np.load(path, allow_pickle=False)
    except ValueError as exc:  # an object array needs pickle: not samples
        raise CliError(f"input={str(path)!r} is not a numeric .npy array: {exc}") from None
    except (OSError, EOFError) as exc:
        raise CliError(f"input={str(path)!r} is not a readable .npy file: {exc}") from None
    shape = f"{data.dtype} {data.shape}"
    if not isinstance(data, np.ndarray) or data.ndim not in (1, 2) or not (
            np.issubdtype(data.dtype, np.integer) or np.issubdtype(data.dtype, np.floating)):
        why = " (complex: give the real signal, e.g. np.real(x))" if np.iscomplexobj(data) else ""
        raise CliError(f"input={str(path)!r}: a .npy recording is a real numeric array (n,) or (n, channels), "
                       f"got {shape}{why}")
    if data.size == 0:
        raise CliError(f"input={str(path)!r} holds no samples ({shape})")
    data = data.reshape(len(data), -1)
    if data.shape[0] < data.shape[1]:  # fewer samples than channels is a channels-first array
        raise CliError(f"input={str(path)!r} is {shape}: fewer samples than channels, so channels first? give "
                       f"(n, channels): np.save(path, x.T)")
    if sample_rate is None:
        raise CliError("sample_rate is required for a .npy recording (its rate is not in the file)")
    return data.astype(np.float64), float(sample_rate), "V"


def _load_audio(path: Path) -> tuple[np.ndarray, float]:
    """Every channel of an audio file's first audio stream, packed or planar, as fractions of full scale."""
    import av

    parts = []
    try:
        with av.open(str(path)) as container:
            if not container.streams.audio:
                raise CliError(f"input={str(path)!r} has no audio stream")
            stream = container.streams.audio[0]
            rate = float(stream.rate or 0)
            for frame in container.decode(stream):
                x = frame.to_ndarray()
                channels = frame.layout.nb_channels
                # planar frames are (channels, n); packed ones (1, n * channels), interleaved
                parts.append(x.T if frame.format.is_planar else x.reshape(-1, channels))
    except av.error.FFmpegError as exc:
        raise CliError(f"input={str(path)!r} is not an audio file PyAV can decode: {exc}") from None
    if not parts or not sum(len(p) for p in parts):
        raise CliError(f"input={str(path)!r} holds no audio samples")
    if not rate > 0:
        raise CliError(f"input={str(path)!r}: its audio stream states no sample rate")
    data = np.concatenate(parts)
    if np.issubdtype(data.dtype, np.unsignedinteger):  # u8 PCM: offset binary
        half = (np.iinfo(data.dtype).max + 1) / 2
        return (data.astype(np.float64) - half) / half, rate
    if np.issubdtype(data.dtype, np.integer):  # integer PCM: to the fraction of full scale
        return data / float(np.iinfo(data.dtype).max), rate
    return data.astype(np.float64), rate


def frames_at(config: SpectrobotCameraConfig, data: np.ndarray, channels: list[int], unit: str,
              ends: list[int], progress: bool) -> Iterator[np.ndarray]:
    """The camera's frame after each end index (exclusive) of the recording, streaming forward. Samples that
    are not finite (NaN, inf) are lost samples to the frame maker: black, counted in `maker.lost`."""
    maker = FrameMaker(config, [unit] * len(channels))
    pushed = 0
    for end in tqdm(ends, desc="rendering", unit="frame", file=sys.stderr, disable=None if progress else True):
        for plane, c in enumerate(channels):
            push_known(maker, data[pushed:end, c], pushed, plane)
        pushed = end
        yield maker.image()


class VideoWriter:
    """Frames appended one by one to a lossless H.264 file (never all in memory)."""

    def __init__(self, path: Path, fps: int) -> None:
        import av

        path.parent.mkdir(parents=True, exist_ok=True)
        self._container = av.open(str(path), "w")
        self._stream = self._container.add_stream("libx264", rate=fps, options={"crf": "0", "preset": "veryfast"})
        self._stream.pix_fmt = "yuvj444p"
        self._started = False

    def add(self, frame: np.ndarray) -> None:
        import av

        if not self._started:
            self._stream.height, self._stream.width = frame.shape[:2]
            self._started = True
        for packet in self._stream.encode(av.VideoFrame.from_ndarray(frame, format="rgb24")):
            self._container.mux(packet)

    def close(self) -> None:
        for packet in self._stream.encode():
            self._container.mux(packet)
        self._container.close()


def render(cfg: RenderConfig) -> dict[str, Any]:
    assert cfg.input is not None and cfg.out is not None
    data, rate, unit = load(cfg.input, cfg.sample_rate)
    unit = cfg.unit or unit
    bad = [c for c in cfg.channels if not 0 <= c < data.shape[1]]
    if bad:
        raise CliError(f"channels={cfg.channels} is invalid: {cfg.input.name} has channels 0..{data.shape[1] - 1}")
    config = file_camera(cfg.camera, rate, cfg.input.name)
    lost = int((~np.isfinite(data[:, cfg.channels])).sum())
    if lost == data.shape[0] * len(cfg.channels):
        raise CliError(f"input={str(cfg.input)!r}: no sample of channels {cfg.channels} is finite (all NaN/inf)")
    fps = cfg.fps or config.fps
    n = len(data)
    suffix = cfg.out.suffix.lower()
    if suffix == ".png":
        if cfg.at_s is not None and cfg.at_s > (n - 1) / rate:
            raise CliError(f"at_s={cfg.at_s:g} is invalid: {cfg.input.name} lasts {n / rate:.3f} s (allowed "
                           f"0..{(n - 1) / rate:.3f})")
        ends = [n if cfg.at_s is None else int(round(cfg.at_s * rate)) + 1]
    else:
        ends = [min(n, int(round(k / fps * rate))) for k in range(1, int(n / rate * fps) + 1)]
        if not ends:
            raise CliError(f"{cfg.input.name} is shorter than one frame period (1/{fps} s)")
    frames = frames_at(config, data, cfg.channels, unit, ends, cfg.progress)
    cfg.out.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".png":
        last = next(frames)
        if cfg.figure:
            fig = figures.figure(7.5, 4.8, 110)
            figures.show_spectrogram(fig.add_subplot(), last, config.spectrogram_settings(),
                                     unit if config.unit is None else config.unit,
                                     title=f"{cfg.input.name} at {ends[-1] / rate:.2f} s\n"
                                           f"{figures.settings_line(config.spectrogram_settings())}")
            figures.save(fig, cfg.out)
        else:
            from PIL import Image

            Image.fromarray(last).save(cfg.out)
    elif suffix == ".npy":  # written frame by frame into the file
        out = np.lib.format.open_memmap(cfg.out, mode="w+", dtype=np.uint8,
                                        shape=(len(ends), config.height, config.width, 3))
        for k, frame in enumerate(frames):
            out[k] = frame
        out.flush()
        del out
    else:
        video = VideoWriter(cfg.out, fps)
        try:
            for frame in frames:
                video.add(frame)
        finally:
            video.close()
    return {"frames": len(ends), "seconds": n / rate, "sample_rate": rate, "unit": unit, "lost": lost}


def main(argv: list[str] | None = None) -> None:
    def body() -> int:
        cfg = parse_config(RenderConfig, argv)
        result = render(cfg)
        lost = f"; {result['lost']} samples NaN/inf, drawn as lost (black)" if result["lost"] else ""
        print(f"{PROG}: {result['frames']} frame(s) of {cfg.input} ({result['seconds']:.2f} s at "
              f"{result['sample_rate']:g} S/s, in {result['unit']}{lost}) -> {cfg.out}")
        return 0

    run_tool(PROG, body)
