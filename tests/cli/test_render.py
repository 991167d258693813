"""spectrobot-render: recordings made elsewhere (audio files through PyAV, .npy with their rate) become the
camera's frames, exactly as the live camera would make them."""

from __future__ import annotations

import av
import numpy as np
import pytest
from audio_files import write_audio

from spectrobot_lerobot import SpectrobotCameraConfig
from spectrobot_lerobot.cli.render import main
from spectrobot_lerobot.frames import render_frame
from spectrobot_lerobot.sources import SimulatedSourceConfig

from .conftest import run_main

FS = 48_000


def write_wav(path, samples: np.ndarray, rate: int) -> None:
    """A 16-bit PCM WAV through PyAV (FFmpeg), as a sound recorder would write it."""
    pcm = np.round(np.clip(samples, -1, 1) * 32767).astype(np.int16)
    with av.open(str(path), "w") as container:
        stream = container.add_stream("pcm_s16le", rate=rate, layout="mono")
        frame = av.AudioFrame.from_ndarray(pcm[None, :], format="s16", layout="mono")
        frame.sample_rate = rate
        for packet in stream.encode(frame):
            container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)


def tone(seconds: float, f: float, rate: int) -> np.ndarray:
    t = np.arange(int(seconds * rate)) / rate
    return 0.5 * np.sin(2 * np.pi * f * t) + 0.01 * np.random.default_rng(0).standard_normal(len(t))


def test_a_wav_becomes_the_cameras_frame_and_the_tone_lands_on_its_row(tmp_path):
    x = tone(3.0, 6_000, FS)
    write_wav(tmp_path / "tap.wav", x, FS)
    assert run_main(main, [f"--input={tmp_path / 'tap.wav'}", f"--out={tmp_path / 'tap.npy'}", "--progress=false",
                           "--camera={db_min: -100, db_max: 0}"]) == 0
    frames = np.load(tmp_path / "tap.npy")
    assert frames.shape == (90, 224, 224, 3)  # one frame per 1/30 s of the recording
    pcm = np.round(np.clip(x, -1, 1) * 32767) / 32767.0  # what the file holds, as fractions of full scale
    config = SpectrobotCameraConfig(source=SimulatedSourceConfig(sample_rate=FS), db_min=-100, db_max=0)
    np.testing.assert_array_equal(frames[-1], render_frame(config, [(pcm, 0)]))
    rows = frames[-1][:, -50:, 0].mean(axis=1)
    expected = round(224 - 6_000 / 24_000 * 224)  # row 0 is the top (24 kHz)
    assert abs(int(np.argmax(rows)) - expected) <= 1


def test_a_npy_needs_its_rate_and_gives_a_png_a_figure_and_a_lossless_video(tmp_path):
    x = tone(1.0, 2_000, 20_000) * 1e-3
    np.save(tmp_path / "run.npy", x)
    assert run_main(main, [f"--input={tmp_path / 'run.npy'}", f"--out={tmp_path / 'x.png'}"]) == 2
    assert run_main(main, [f"--input={tmp_path / 'run.npy'}", "--sample_rate=20000", f"--out={tmp_path / 'x.png'}",
                           "--camera={n_fft: 64}"]) == 0
    from PIL import Image

    png = np.asarray(Image.open(tmp_path / "x.png"))
    config = SpectrobotCameraConfig(n_fft=64)
    np.testing.assert_array_equal(png, render_frame(config, [(x, 0)], source_unit="V"))
    assert run_main(main, [f"--input={tmp_path / 'run.npy'}", "--sample_rate=20000", f"--out={tmp_path / 'f.png'}",
                           "--figure=true"]) == 0
    assert Image.open(tmp_path / "f.png").size == (825, 528)
    assert run_main(main, [f"--input={tmp_path / 'run.npy'}", "--sample_rate=20000", f"--out={tmp_path / 'x.mp4'}",
                           "--camera={n_fft: 64}", "--progress=false"]) == 0
    with av.open(str(tmp_path / "x.mp4")) as container:
        decoded = [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]
    assert len(decoded) == 30
    np.testing.assert_array_equal(decoded[-1], png)  # lossless: the video holds the frames exactly


@pytest.mark.parametrize(("argv", "words"), [
    (["--input=nope.wav", "--out=x.png"], ["no such file"]),
    (["--input=x.wav", "--out=x.gif"], ["out='x.gif'", ".png, .mp4 or .npy"]),
    (["--input=x.wav", "--out=x.png", "--camera={source: {type: teensy}}"], ["camera.source"]),
])
def test_bad_settings_name_the_setting(argv, words, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert run_main(main, argv) == 2
    err = capsys.readouterr().err
    for w in words:
        assert w in err


def write_multichannel(path, x: np.ndarray, rate: int, codec: str, fmt: str) -> None:
    """(n, channels) samples written by PyAV: packed (s16) or planar (s16p) frames."""
    write_audio(path, x, rate, codec, fmt)
    with av.open(str(path)) as container:  # the layout the decoder really hands back is the one under test
        frame = next(container.decode(audio=0))
        assert frame.format.is_planar == (fmt == "s16p") and frame.layout.nb_channels == x.shape[1]


LAYOUTS = {  # file, codec, frame format: what a decoder hands back
    "packed WAV": ("x.wav", "pcm_s16le", "s16"),
    "packed FLAC": ("x.flac", "flac", "s16"),
    "planar NUT": ("x.nut", "pcm_s16le_planar", "s16p"),
}


@pytest.mark.parametrize("layout", sorted(LAYOUTS))
def test_every_channel_of_a_packed_or_planar_file_renders_at_its_length_and_tone(layout, tmp_path):
    name, codec, fmt = LAYOUTS[layout]
    freqs = [1_000, 5_000, 11_000]
    t = np.arange(2 * FS) / FS
    x = np.stack([0.5 * np.sin(2 * np.pi * f * t) for f in freqs], axis=1)
    write_multichannel(tmp_path / name, x, FS, codec, fmt)
    out = tmp_path / "f.npy"
    assert run_main(main, [f"--input={tmp_path / name}", f"--out={out}", "--progress=false",
                           "--channels=[2, 0, 1]", "--camera={db_min: -100, db_max: 0}"]) == 0
    frames = np.load(out)
    assert frames.shape == (60, 224, 224, 3)  # 2 s, not 6 s: the channels are not run together
    pcm = np.round(x * 32767) / 32767.0
    config = SpectrobotCameraConfig(source=SimulatedSourceConfig(sample_rate=FS), db_min=-100, db_max=0)
    expected = render_frame(config, [(pcm[:, 2], 0), (pcm[:, 0], 0), (pcm[:, 1], 0)])
    np.testing.assert_array_equal(frames[-1], expected)  # each plane exactly its channel
    for plane, f in enumerate([freqs[2], freqs[0], freqs[1]]):
        rows = frames[-1][:, -50:, plane].mean(axis=1)
        assert abs(int(np.argmax(rows)) - round(224 - f / 24_000 * 224)) <= 1, (plane, f)


def test_a_channel_of_a_stereo_file_is_that_channel_alone(tmp_path):
    t = np.arange(FS) / FS
    x = np.stack([0.5 * np.sin(2 * np.pi * 1_000 * t), 0.5 * np.sin(2 * np.pi * 7_000 * t)], axis=1)
    write_multichannel(tmp_path / "s.wav", x, FS, "pcm_s16le", "s16")
    assert run_main(main, [f"--input={tmp_path / 's.wav'}", f"--out={tmp_path / 'r.png'}", "--channels=[1]",
                           "--camera={db_min: -100, db_max: 0}"]) == 0
    from PIL import Image

    png = np.asarray(Image.open(tmp_path / "r.png"))
    rows = png[:, -50:, 0].mean(axis=1)
    assert abs(int(np.argmax(rows)) - round(224 - 7_000 / 24_000 * 224)) <= 1  # 7 kHz, not 1 kHz or 500 Hz
    assert rows[round(224 - 1_000 / 24_000 * 224)] < 60 and rows[round(224 - 23_500 / 24_000 * 224)] < 60
