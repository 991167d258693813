"""The fault matrix, file rows: recordings and settings handed to `spectrobot-render`, run as the installed
console script. Every row is an attack with its exact outcome: the exit status and the words of its one
`error:` line (no traceback), or, for what must work, exit 0 and what the output shows."""

from __future__ import annotations

import sys
import wave
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np
import pytest
from audio_files import write_audio

BIN = Path(sys.executable).parent
FS = 48_000


def empty_wav(path: Path) -> Path:
    """A WAV header with no samples (the stdlib's writer: PyAV writes no file without a packet)."""
    with wave.open(str(path), "wb") as f:
        f.setnchannels(1)
        f.setsampwidth(2)
        f.setframerate(FS)
    return path


def tones(seconds: float, rate: int, freqs: list[float]) -> np.ndarray:
    t = np.arange(int(seconds * rate)) / rate
    return np.stack([0.5 * np.sin(2 * np.pi * f * t) for f in freqs], axis=1)


def npy(path: Path, x: np.ndarray) -> Path:
    np.save(path, x, allow_pickle=True)
    return path


@dataclass(frozen=True)
class Attack:
    name: str
    make: Callable[[Path], Path]  # writes the input into a folder, returns its path
    args: tuple[str, ...]
    code: int
    words: tuple[str, ...]  # in the one error line (exit != 0) or in stdout (exit 0)
    out: str = "out.png"


NOISE = np.random.default_rng(0).standard_normal(60_000) * 1e-3
ATTACKS = [
    Attack("npy channels first (3, 60000)", lambda d: npy(d / "x.npy", np.stack([NOISE] * 3)),
           ("--sample_rate=20000",), 2, ("float64 (3, 60000)", "channels first", "x.T")),
    Attack("complex npy", lambda d: npy(d / "x.npy", NOISE + 1j * NOISE), ("--sample_rate=20000",), 2,
           ("complex128", "complex: give the real signal")),
    Attack("all-NaN npy", lambda d: npy(d / "x.npy", np.full(60_000, np.nan)), ("--sample_rate=20000",), 2,
           ("no sample of channels [0] is finite",)),
    Attack("NaN in a npy: lost samples, counted", lambda d: npy(d / "x.npy", np.where(
        np.arange(60_000) < 1000, np.nan, NOISE)), ("--sample_rate=20000",), 0, ("1000 samples NaN/inf",)),
    Attack("0-sample npy", lambda d: npy(d / "x.npy", np.empty(0)), ("--sample_rate=20000",), 2,
           ("holds no samples",)),
    Attack("object npy", lambda d: npy(d / "x.npy", np.array([1, "a"], dtype=object)),
           ("--sample_rate=20000",), 2, ("not a numeric .npy array",)),
    Attack("bool npy", lambda d: npy(d / "x.npy", np.zeros(60_000, bool)), ("--sample_rate=20000",), 2,
           ("real numeric array",)),
    Attack("empty WAV", lambda d: empty_wav(d / "x.wav"), (), 2, ("holds no audio samples",)),
    Attack("not audio", lambda d: (d / "x.wav").write_bytes(b"RIFF nonsense") and d / "x.wav", (), 2,
           ("not an audio file PyAV can decode",)),
    Attack("--at_s=nan", lambda d: write_audio(d / "x.wav", tones(1, FS, [1000]), FS), ("--at_s=nan",), 2,
           ("at_s=nan is invalid",)),
    Attack("--at_s past the end", lambda d: write_audio(d / "x.wav", tones(1, FS, [1000]), FS), ("--at_s=5",), 2,
           ("at_s=5 is invalid", "lasts 1.000 s")),
    Attack("--fps=0", lambda d: write_audio(d / "x.wav", tones(1, FS, [1000]), FS), ("--fps=0",), 2,
           ("fps=0 is invalid: allowed 1..240",), "out.npy"),
    Attack("--fps=100000", lambda d: write_audio(d / "x.wav", tones(1, FS, [1000]), FS), ("--fps=100000",), 2,
           ("fps=100000 is invalid: allowed 1..240",), "out.npy"),
    Attack("--channels past the file's", lambda d: write_audio(d / "x.wav", tones(1, FS, [1000, 3000]), FS),
           ("--channels=[2]",), 2, ("channels=[2] is invalid", "channels 0..1")),
    Attack("--channels repeated", lambda d: write_audio(d / "x.wav", tones(1, FS, [1000, 3000]), FS),
           ("--channels=[1, 1]",), 2, ("channels=[1, 1] is invalid",)),
    Attack("a 1 MS/s npy", lambda d: npy(d / "x.npy", np.random.default_rng(1).standard_normal(1_200_000)),
           ("--sample_rate=1000000",), 0, ("1.20 s at 1e+06 S/s",)),
    Attack("a 384 kHz WAV", lambda d: write_audio(d / "x.wav", tones(1, 384_000, [50_000]), 384_000), (), 0,
           ("1.00 s at 384000 S/s",)),
    Attack("f_max 20000 on a 48 kS/s WAV", lambda d: write_audio(d / "x.wav", tones(1, FS, [1000]), FS),
           ("--camera={f_max: 20000}",), 0, ("1.00 s at 48000 S/s",)),
    Attack("f_max above the file's Nyquist", lambda d: write_audio(d / "x.wav", tones(1, FS, [1000]), FS),
           ("--camera={f_max: 30000}",), 2, ("f_max=30000 is invalid", "24000", "x.wav, sampled at 48000 S/s")),
    Attack("an unknown camera setting", lambda d: write_audio(d / "x.wav", tones(1, FS, [1000]), FS),
           ("--camera={nfft: 64}",), 2, ("camera: nfft unknown", "n_fft")),
    Attack("camera.channels instead of --channels", lambda d: write_audio(d / "x.wav", tones(1, FS, [1000]), FS),
           ("--camera={channels: [0, 1]}",), 2, ("camera.channels is invalid here", "--channels")),
    Attack("a negative sample rate", lambda d: npy(d / "x.npy", NOISE), ("--sample_rate=-5",), 2,
           ("sample_rate=-5", "allowed (0, 1e+07] S/s")),
    Attack("a rate against the file's", lambda d: write_audio(d / "x.wav", tones(1, FS, [1000]), FS),
           ("--sample_rate=44100",), 2, ("sample_rate=44100 is invalid", "48000")),
]


def check(attack: Attack, code: int, out: str, err: str, folder: Path) -> None:
    assert code == attack.code, err[-3000:]
    assert "Traceback" not in err
    if attack.code:
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("spectrobot-render: error: "), err
        text = lines[0]
        assert not (folder / attack.out).exists()
    else:
        text = out
        assert (folder / attack.out).is_file()
    for w in attack.words:
        assert w in text, text


@pytest.mark.parametrize("attack", ATTACKS, ids=[a.name for a in ATTACKS])
def test_render_attack(attack: Attack, tmp_path, capsys, monkeypatch):
    """Through the tool's main(), as the console script calls it (each row costs no interpreter start)."""
    from spectrobot_lerobot.cli.render import main

    monkeypatch.chdir(tmp_path)
    path = attack.make(tmp_path)
    with pytest.raises(SystemExit) as exit_:
        main([f"--input={path}", f"--out={tmp_path / attack.out}", *attack.args, "--progress=false"])
    captured = capsys.readouterr()
    check(attack, exit_.value.code, captured.out, captured.err, tmp_path)


# one refused input file and one refused setting as a real process (every row runs through main() above)
SCRIPT_ROWS = ("empty WAV", "--fps=0")


def _render_job(name: str, work: Path) -> dict:
    """The installed spectrobot-render on the row's input, a process of its own in the session's lane."""
    attack = next(a for a in ATTACKS if a.name == name)
    path = attack.make(work)
    return {"argv": [str(BIN / "spectrobot-render"), f"--input={path}", f"--out={work / attack.out}", *attack.args,
                     "--progress=false"], "timeout": 120}


def _full_disk_job(work: Path) -> dict:
    """A stock lerobot-record run whose raw_dir is a 256 kB tmpfs (a private mount namespace); exit 97: no
    unshare (util-linux) here."""
    import shlex

    raw = work / "raw"
    raw.mkdir()
    cameras = f"{{tactile: {{type: spectrobot, source: {{type: sim_world, sample_rate: 20000}}, raw_dir: {raw}}}}}"
    record = [str(BIN / "lerobot-record"), "--robot.type=spectrobot_sim_so101", "--robot.sample_rate=20000",
              f"--robot.cameras={cameras}", "--teleop.type=spectrobot_sim_expert", "--dataset.repo_id=local/full",
              f"--dataset.root={work / 'full'}", "--dataset.push_to_hub=false", "--dataset.single_task=t",
              "--dataset.num_episodes=1", "--dataset.episode_time_s=20", "--dataset.reset_time_s=0",
              "--dataset.fps=30", "--play_sounds=false"]
    inner = f"mount -t tmpfs -o size=256k none {shlex.quote(str(raw))} && exec {shlex.join(record)}"
    script = f"command -v unshare >/dev/null || exit 97; exec unshare -rm sh -c {shlex.quote(inner)}"
    return {"argv": ["sh", "-c", script], "timeout": 240}


LANE_JOBS = {f"render_script[{name}]": partial(_render_job, name) for name in SCRIPT_ROWS} | {
    "full_disk_record": _full_disk_job}


@pytest.mark.parametrize("name", SCRIPT_ROWS)
def test_render_attack_through_the_installed_script(name, lane):
    """A few rows again as a real process (run in the session's lane): exit status and stderr as a shell sees
    them."""
    job = lane[f"render_script[{name}]"]
    result = job.result()
    check(next(a for a in ATTACKS if a.name == name), result.returncode, result.stdout, result.stderr, job.work)


def test_debug_adds_the_traceback_to_the_one_line(tmp_path, capsys, monkeypatch):
    from spectrobot_lerobot.cli.render import main

    path = npy(tmp_path / "x.npy", np.stack([NOISE] * 3))
    args = [f"--input={path}", f"--out={tmp_path / 'o.png'}", "--sample_rate=20000"]
    for debug_args, env in (([], None), (["--debug"], None), ([], "1")):
        if env is None:
            monkeypatch.delenv("SPECTROBOT_DEBUG", raising=False)
        else:
            monkeypatch.setenv("SPECTROBOT_DEBUG", env)
        with pytest.raises(SystemExit) as exit_:
            main([*args, *debug_args])
        err = capsys.readouterr().err
        assert exit_.value.code == 2 and err.strip().splitlines()[-1].startswith("spectrobot-render: error: ")
        assert ("Traceback" in err) == bool(debug_args or env), err


def test_an_unforeseen_error_is_one_line_with_exit_1(tmp_path, capsys, monkeypatch):
    from spectrobot_lerobot.cli import render

    def broken(*args, **kwargs):
        raise KeyError("nowhere")

    monkeypatch.delenv("SPECTROBOT_DEBUG", raising=False)
    monkeypatch.setattr(render, "load", broken)
    with pytest.raises(SystemExit) as exit_:
        render.main([f"--input={tmp_path / 'x.wav'}", f"--out={tmp_path / 'o.png'}"])
    err = capsys.readouterr().err
    assert exit_.value.code == 1
    assert err == ("spectrobot-render: error: KeyError: 'nowhere' (--debug or SPECTROBOT_DEBUG=1 for the "
                   "traceback)\n")


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_a_full_disk_stops_lerobot_record_naming_the_sidecar_and_the_cause(lane):
    """A stock lerobot-record run whose raw_dir is a 256 kB tmpfs (run in the session's lane): the disk fills
    within a second or two, and the camera's next read raises, so the recording stops instead of going on
    without its raw samples."""
    job = lane["full_disk_record"]
    out = job.result()
    if out.returncode == 97:
        pytest.skip("needs unshare (util-linux) for a private tmpfs")
    assert out.returncode != 0, out.stderr[-3000:]
    assert job.span[1] - job.span[0] < 120  # stopped at the fault, not after the 20 s episode and the encoding
    assert "the raw sidecar stopped writing to" in out.stderr and "No space left on device" in out.stderr, \
        out.stderr[-3000:]
    assert str(job.work / "raw") in out.stderr
