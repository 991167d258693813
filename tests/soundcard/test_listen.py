"""spectrobot-listen: the signal chain against scipy, and the tool end to end through real ALSA devices."""

from __future__ import annotations

import time

import numpy as np
import pytest
from scipy import signal
from sound_fakes import AlsaHome, tone_modules

from spectrobot_lerobot import SpectrobotCamera, SpectrobotCameraConfig
from spectrobot_lerobot.cli.listen import ListenConfig, main
from spectrobot_lerobot.dsp.sonify import Sonifier, resampler_for
from spectrobot_lerobot.listen import ListenSettings
from spectrobot_lerobot.sources.base import open_sources
from spectrobot_lerobot.sources.simulated import SimulatedSignal, SimulatedSourceConfig
from spectrobot_lerobot.sources.soundcard import SoundcardSourceConfig

TONE_HZ, SOURCE_RATE, OUT_RATE = 30_000, 192_000, 48_000
BAND, SHIFT = (25_000.0, 45_000.0), 24_000.0  # the 30 kHz tone plays at 6 kHz


def _peak_hz(y: np.ndarray, rate: float) -> float:
    spectrum = np.abs(np.fft.rfft(y * np.hanning(len(y))))
    return float(np.fft.rfftfreq(len(y), 1 / rate)[np.argmax(spectrum)])


# ---- the chain (pure) -----------------------------------------------------------------------------------------
@pytest.mark.parametrize(("rate_in", "rate_out"), [(192_000, 48_000), (200_000, 48_000), (20_000, 44_100)])
def test_the_streaming_resampler_equals_upfirdn_for_any_block_split(rate_in, rate_out):
    r = resampler_for(rate_in, rate_out, 0.4 * min(rate_in, rate_out))
    x = np.random.default_rng(0).standard_normal(30_000)
    whole = signal.upfirdn(r.taps, x, r.up, r.down)
    cuts = np.sort(np.random.default_rng(1).choice(np.arange(1, len(x)), 25, replace=False))
    y = np.concatenate([r.process(part) for part in np.split(x, cuts)])
    assert len(y) == (len(x) * r.up - 1) // r.down + 1
    np.testing.assert_allclose(y, whole[:len(y)], rtol=0, atol=1e-12)


def test_a_shifted_band_keeps_its_tone_level_and_lands_shift_hz_lower():
    t = np.arange(SOURCE_RATE) / SOURCE_RATE
    x = 0.5 * np.sin(2 * np.pi * TONE_HZ * t) + 0.5 * np.sin(2 * np.pi * 60_000 * t)  # 60 kHz: outside the band
    son = Sonifier(SOURCE_RATE, OUT_RATE, BAND, SHIFT, gain_db=3.0)
    y = np.concatenate([son.process(part) for part in np.array_split(x, 41)])
    whole = Sonifier(SOURCE_RATE, OUT_RATE, BAND, SHIFT, gain_db=3.0).process(x)
    np.testing.assert_allclose(y, whole, atol=1e-12)  # block splits are inaudible
    steady = y[OUT_RATE // 10:]
    assert _peak_hz(steady, OUT_RATE) == pytest.approx(TONE_HZ - SHIFT, abs=2)
    assert np.sqrt(np.mean(steady ** 2)) == pytest.approx(0.5 / np.sqrt(2) * 10 ** (3 / 20), rel=0.02)
    assert son.clipped == 0


@pytest.mark.parametrize("divide", [2, 5, 8])
def test_frequency_division_plays_every_tone_at_its_frequency_over_divide_at_its_level(divide):
    rate = 200_000
    t = np.arange(rate) / rate
    for tone in (30_000, 60_000, 90_000):
        x = 0.5 * np.sin(2 * np.pi * tone * t)
        son = Sonifier(rate, OUT_RATE, (20_000, 100_000 if divide > 4 else 40_000), gain_db=0.0, divide=divide)
        y = np.concatenate([son.process(part) for part in np.array_split(x, 37)])
        whole = Sonifier(rate, OUT_RATE, (20_000, 100_000 if divide > 4 else 40_000), divide=divide).process(x)
        np.testing.assert_allclose(y, whole, atol=1e-12)  # block splits are inaudible
        steady = y[OUT_RATE // 4:-OUT_RATE // 20]  # past the fade-in: one FRAME of synthesis overlap
        level = np.sqrt(np.mean(steady ** 2))
        if divide <= 4 and tone > 40_000:  # outside the band: cut, not folded in
            assert level < 1e-3 * 0.5
            continue
        assert _peak_hz(steady, OUT_RATE) == pytest.approx(tone / divide, abs=2)
        assert level == pytest.approx(0.5 / np.sqrt(2), rel=0.03)
        windows = steady[:len(steady) // 240 * 240].reshape(-1, 240)  # 5 ms: no warble, no dropout
        rms = np.sqrt(np.mean(windows ** 2, axis=1))
        assert rms.min() > 0.9 * level and rms.max() < 1.1 * level


@pytest.mark.parametrize(("divide", "band", "shift"), [(1, BAND, SHIFT), (5, (20_000.0, 100_000.0), 0.0)])
def test_a_nan_or_inf_sample_plays_as_silence_and_does_not_poison_the_chain(divide, band, shift):
    x = 0.5 * np.sin(2 * np.pi * TONE_HZ * np.arange(SOURCE_RATE) / SOURCE_RATE)
    x[1000], x[2000] = np.nan, np.inf
    son = Sonifier(SOURCE_RATE, OUT_RATE, band, shift, divide=divide)
    y = son.process(x)
    assert np.isfinite(y).all() and son.nonfinite == 2
    assert np.sqrt(np.mean(y[-OUT_RATE // 4:] ** 2)) > 0.3  # the tone plays on


@pytest.mark.parametrize(("changes", "names"), [
    ({"shift_hz": 5_000}, ["shift_hz=5000", "above half the band's width, 10000"]),
    ({"shift_hz": 26_000}, ["shift_hz=26000", "at most band_low"]),
    ({"shift_hz": 0}, ["band_high=45000", "plays up to 45000 Hz", "output_rate=48000", "21600"]),
    ({"band_high": 120_000}, ["band_high=120000", "Nyquist", "192000"]),
    ({"band_low": 50_000}, ["band_low=50000", "below band_high"]),
    ({"gain_db": 200}, ["gain_db=200", "-80 to 80 dB"]),
    ({"output": " "}, ["output=' '"]),
    ({"divide": 2}, ["shift_hz=24000 and divide=2", "use one"]),
    ({"divide": 0, "shift_hz": 0}, ["divide=0", "1 to 16"]),
    ({"divide": 2.5, "shift_hz": 0}, ["divide=2.5"]),
    ({"divide": 2, "shift_hz": 0, "band_high": 90_000}, ["band_high=90000 with divide=2", "raise divide to 5"]),
])
def test_bad_listen_settings_name_the_field(changes, names):
    fields = {"camera": SpectrobotCameraConfig(source=SoundcardSourceConfig(sample_rate=SOURCE_RATE)),
              "band_low": BAND[0], "band_high": BAND[1], "shift_hz": SHIFT, **changes}
    with pytest.raises(ValueError) as err:
        ListenConfig(**fields)
    for name in names:
        assert name in str(err.value)


@pytest.mark.parametrize(("rate", "shift", "band"), [(48_000, 0, (0, 21_600)), (20_000, 0, (0, 10_000)),
                                                     (192_000, 24_000, (0, 45_600))])
def test_the_default_band_is_the_cameras_cut_to_what_the_output_carries(rate, shift, band):
    camera = SpectrobotCameraConfig(source=SoundcardSourceConfig(sample_rate=rate))
    if shift:
        camera = SpectrobotCameraConfig(source=SoundcardSourceConfig(sample_rate=rate), f_min=25_000)
    cfg = ListenConfig(camera=camera, shift_hz=shift)
    assert cfg.band == (band[0] or camera.f_min, band[1])


def test_a_bad_command_line_exits_2_with_the_message(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--camera.source.type=soundcard", "--camera.source.device=card", "--shift_hz=-3"])
    assert exit_.value.code == 2 and "shift_hz=-3" in capsys.readouterr().err


# ---- end to end: a 192 kS/s tone in, the played audio read back from an ALSA file sink ------------------
@pytest.fixture
def rig(alsa: AlsaHome, pulse_factory):
    """`card`: a 30 kHz tone at 192 kS/s (a sound server's null-sink monitor, paced); `speaker`: ALSA's file
    plugin in front of a 48 kS/s null sink (paced), writing what is played to `rig.played`."""
    pulse = pulse_factory(tone_modules("tone", SOURCE_RATE, TONE_HZ), f"module-null-sink sink_name=out rate={OUT_RATE}")
    pulse.hold_latency("tone.monitor")
    alsa.add("card", pulse.pcm("tone.monitor"))
    alsa.add("outpulse", pulse.pcm("out"))
    alsa.played = alsa.add_file_sink("speaker", slave="outpulse")
    alsa.refresh()
    return alsa


ARGS = ["--camera.source.type=soundcard", "--camera.source.device=card", f"--camera.source.sample_rate={SOURCE_RATE}",
        "--output=speaker", f"--band_low={BAND[0]:g}", f"--band_high={BAND[1]:g}", f"--shift_hz={SHIFT:g}"]


def _check_played(path, seconds: float, level: float) -> None:
    y = np.fromfile(path, "<f4").reshape(-1, 2)
    assert np.array_equal(y[:, 0], y[:, 1])
    y = y[:, 0].astype(np.float64)
    assert len(y) >= (seconds - 1.5) * OUT_RATE  # less the first block's wait and what is in flight at the end
    sound = np.flatnonzero(np.abs(y) > 0.01)
    steady = y[sound[0] + OUT_RATE // 10:sound[-1] - OUT_RATE // 10]
    assert len(steady) >= (seconds - 2.0) * OUT_RATE
    assert _peak_hz(steady, OUT_RATE) == pytest.approx(TONE_HZ - SHIFT, abs=2)
    assert np.sqrt(np.mean(steady ** 2)) == pytest.approx(level / np.sqrt(2), rel=0.03)
    # no dropout: every 5 ms of the tone has the tone's level (a lost block would leave a hole or a click)
    windows = steady[:len(steady) // 240 * 240].reshape(-1, 240)
    rms = np.sqrt(np.mean(windows ** 2, axis=1))
    assert rms.min() > 0.9 * level / np.sqrt(2) and rms.max() < 1.1 * level / np.sqrt(2)


def test_listen_plays_the_shifted_tone_into_an_alsa_file_sink(rig, capsys):
    with pytest.raises(SystemExit) as exit_:
        main([*ARGS, "--gain_db=-6", "--seconds=4"])
    out = capsys.readouterr()
    assert exit_.value.code == 0, out.err
    assert "0 lost samples played as silence, 0 output underflows, 0 clipped" in out.out
    _check_played(rig.played, 4.0, 0.5 * 10 ** (-6 / 20))
    assert not open_sources()


def _offline(cfg: ListenConfig, seconds: float) -> np.ndarray:
    """What the listener plays for the first `seconds` of its simulated source, sonified offline in one go."""
    rate = cfg.camera.sample_rate
    x = SimulatedSignal(cfg.camera.source.seed, rate).generate(0, 0, int((seconds + 1) * rate))  # from its first sample
    return cfg.listener().sonifier.process(x).astype(np.float32)


def _assert_plays_the_offline_chain(y: np.ndarray, want: np.ndarray) -> int:
    """`y` (played) is `want` sample for sample from the first sound on (the prefill before it is silence);
    returns how many samples were compared."""
    assert np.abs(want[:OUT_RATE]).max() > 0.05  # a signal to compare, not silence
    start = int(np.flatnonzero(np.abs(y) > 0)[0]) - int(np.flatnonzero(np.abs(want) > 0)[0])  # after the prefill
    n = len(y) - start
    np.testing.assert_allclose(y[start:], want[:n], rtol=0, atol=1e-6 * np.abs(want[:n]).max())
    return n


def test_listen_divides_by_two_exactly_as_the_offline_chain_in_simulated_time(alsa, capsys):
    """--divide through the tool, PortAudio and ALSA's file plugin over `null`, fed by the unpaced simulated
    source: as fast as the chain runs, so no real-time wait (the pitch and level of a divided tone are the
    pure chain's test above; keeping up with a paced card is the shifted tone's test below)."""
    played = alsa.add_file_sink("fast_speaker")
    alsa.refresh()
    argv = ["--camera.source.type=simulated", "--camera.source.seed=4", "--camera.source.paced=false",
            "--camera.n_fft=512", "--output=fast_speaker", f"--output_rate={OUT_RATE}", "--gain_db=20", "--divide=2"]
    with pytest.raises(SystemExit) as exit_:
        main([*argv, "--seconds=1"])
    out = capsys.readouterr()
    assert exit_.value.code == 0, out.err
    assert "divided by 2" in out.out and "0 lost samples played as silence, 0 output underflows" in out.out
    y = np.fromfile(played, "<f4").reshape(-1, 2)
    assert np.array_equal(y[:, 0], y[:, 1])
    camera = SpectrobotCameraConfig(source=SimulatedSourceConfig(seed=4, paced=False), n_fft=512)
    cfg = ListenConfig(camera=camera, output="fast_speaker", output_rate=OUT_RATE, gain_db=20, divide=2)
    seconds = len(y) / OUT_RATE
    assert seconds >= 2.0  # 1 s of wall time plays several seconds of an unpaced stream
    assert _assert_plays_the_offline_chain(y[:, 0], _offline(cfg, seconds)) >= (seconds - 0.5) * OUT_RATE
    assert not open_sources()


def test_sixty_seconds_of_stream_play_without_a_dropout_in_simulated_time(alsa):
    """60 s of a sensor's stream through the whole chain, in simulated time: the unpaced simulated source
    into ALSA's file plugin over `null` (both as fast as the chain runs), through PortAudio. What was played
    is the offline sonification of the same 60 s, sample for sample: no block lost, repeated or reordered,
    no filter restarted. (Keeping up with real time is the paced tests' part, above and below.)"""
    played = alsa.add_file_sink("fast_speaker")
    alsa.refresh()
    camera = SpectrobotCameraConfig(source=SimulatedSourceConfig(seed=4, paced=False), n_fft=512)
    cfg = ListenConfig(camera=camera, output="fast_speaker", output_rate=OUT_RATE, gain_db=20)
    listener = cfg.listener()
    listener.start()
    try:
        deadline = time.monotonic() + 240  # a hang, not a speed: 60 s of stream take a few seconds here
        while listener.played < 60 * OUT_RATE and listener.error is None:
            assert time.monotonic() < deadline, f"played {listener.played / OUT_RATE:.1f} s of 60"
            time.sleep(0.05)
    finally:
        listener.stop()
    assert listener.error is None and listener.filled == 0 and listener.restarts == 0
    y = np.fromfile(played, "<f4").reshape(-1, 2)
    assert np.array_equal(y[:, 0], y[:, 1])
    n = _assert_plays_the_offline_chain(y[:, 0], _offline(cfg, len(y) / OUT_RATE))
    assert n >= 59 * OUT_RATE  # less what is in flight when the stream closes


def test_the_listener_shares_the_cameras_connection(rig):
    camera_cfg = SpectrobotCameraConfig(source=SoundcardSourceConfig(device="card", sample_rate=SOURCE_RATE),
                                        n_fft=512)
    cam = SpectrobotCamera(camera_cfg)
    cam.connect(warmup=False)
    listener = ListenConfig(camera=camera_cfg, output="speaker", band_low=BAND[0], band_high=BAND[1],
                            shift_hz=SHIFT).listener()
    try:
        listener.start()
        try:
            assert open_sources() == {("soundcard", "card"): 2}  # one device connection for both
            cam.read()
            listener.wait(3.0)  # an idle null sink takes up to 2 s to take its first block
            assert listener.error is None and listener.played > 0.5 * OUT_RATE
        finally:
            listener.stop()
        assert open_sources() == {("soundcard", "card"): 1}
        cam.read()  # the camera goes on
    finally:
        cam.disconnect()


def test_a_camera_with_listen_plays_its_own_source_inside_the_recording(rig):
    # the teleoperator hears the sensor from inside lerobot-record: the camera's `listen` setting, parsed from
    # the mapping --robot.cameras gives, on the camera's own connection
    from spectrobot_lerobot.config import camera_config

    cfg = camera_config({"type": "spectrobot", "n_fft": 512,
                         "source": {"type": "soundcard", "device": "card", "sample_rate": SOURCE_RATE},
                         "listen": {"output": "speaker", "band_low": BAND[0], "band_high": BAND[1],
                                    "shift_hz": SHIFT, "gain_db": -6}})
    cam = SpectrobotCamera(cfg)
    cam.connect(warmup=False)
    try:
        assert open_sources() == {("soundcard", "card"): 2}  # camera + its listener: one device connection
        t_end = time.monotonic() + 5.0
        while time.monotonic() < t_end:
            cam.read()
        assert cam._listener.error is None and cam._listener.stats["underflows"] == 0
    finally:
        cam.disconnect()
    assert not open_sources() and cam._listener is None
    _check_played(rig.played, 5.0, 0.5 * 10 ** (-6 / 20))


def test_bad_listen_settings_in_a_camera_are_refused_at_configuration():
    from spectrobot_lerobot.config import camera_config

    with pytest.raises(ValueError, match=r"listen: gain_db=200(\.0)? is invalid"):
        camera_config({"listen": {"gain_db": 200}})
    with pytest.raises(ValueError, match="listen: volume unknown; allowed: output, output_rate"):
        camera_config({"listen": {"volume": 3}})
    with pytest.raises(ValueError, match="listen='loud' is invalid: give a mapping of output, output_rate"):
        camera_config({"listen": "loud"})
    with pytest.raises(ValueError, match="listen: band_high=30000 is invalid.*Nyquist"):  # checked against the camera
        SpectrobotCameraConfig(listen=ListenSettings(band_high=30_000))
    with pytest.raises(ValueError, match="listen=.* is invalid: give a mapping"):  # typed, as `source` is
        SpectrobotCameraConfig(listen={"gain_db": 3})


def test_a_cameras_listen_settings_are_typed_and_survive_a_round_trip():
    import draccus

    from spectrobot_lerobot.config import camera_config

    cfg = camera_config({"listen": {"output": "speaker", "gain_db": 20}})
    assert isinstance(cfg.listen, ListenSettings) and cfg.listen.gain_db == 20.0
    assert draccus.decode(SpectrobotCameraConfig, draccus.encode(cfg)) == cfg
