"""The sound-card source through real ALSA PCMs, PortAudio and sounddevice (no mock of any of them)."""

from __future__ import annotations

import subprocess
import sys
import time
from itertools import pairwise

import numpy as np
import pytest
from sound_fakes import AlsaHome, tone_modules

from spectrobot_lerobot import SpectrobotCamera, SpectrobotCameraConfig, render_spectrogram
from spectrobot_lerobot.config import camera_config
from spectrobot_lerobot.errors import SourceConfigError, SourceConnectionError, SourceLostError
from spectrobot_lerobot.sources.base import acquire_source, open_sources, release_source
from spectrobot_lerobot.sources.portaudio import portaudio, resolve_device
from spectrobot_lerobot.sources.soundcard import SoundcardSource, SoundcardSourceConfig, StreamClock


# ---- configuration (no device needed) ---------------------------------------------------------------
def test_the_config_decodes_as_a_camera_mapping_and_picks_the_soundcard_chain():
    cfg = camera_config({"source": {"type": "soundcard", "device": "USB Audio", "channel": 1, "sample_rate": 96000}})
    assert isinstance(cfg.source, SoundcardSourceConfig)
    assert (cfg.source.device, cfg.source.channel, cfg.sample_rate, cfg.source.chain) == ("USB Audio", 1, 96000,
                                                                                          "soundcard")
    assert camera_config({"source": {"type": "soundcard", "device": 3}}).source.device == 3
    spec = cfg.source.spec()
    assert (spec.type, spec.address, dict(spec.options)) == ("soundcard", "USB Audio",
                                                             {"sample_rate": 96000.0, "channels": None})
    # two cameras on two channels of one card: one connection (equal spec keys and options)
    other = SoundcardSourceConfig(device="USB Audio", channel=0, sample_rate=96000)
    assert other.spec() == spec


@pytest.mark.parametrize(("fields", "names"), [
    ({"device": ""}, ["source.device=''", "spectrobot-find"]),
    ({"device": -1}, ["source.device=-1"]),
    ({"channel": "left"}, ["source.channel='left'", "'ch0'"]),
    ({"channel": 64}, ["source.channel=64", "0..63"]),
    ({"channels": 0}, ["source.channels=0", "from 1 to 64"]),
    ({"channels": 2, "channel": 2}, ["source.channel=2", "source.channels=2", "0..1"]),
    ({"full_scale_v": 0}, ["source.full_scale_v=0", "> 0", "FS"]),
    ({"full_scale_v": float("nan")}, ["source.full_scale_v=nan"]),
    ({"sample_rate": 1e6}, ["source.sample_rate=1000000", "768000", "'soundcard'"]),
])
def test_bad_settings_name_the_field_and_what_is_allowed(fields, names):
    with pytest.raises(ValueError) as err:
        SoundcardSourceConfig(**fields)
    for name in names:
        assert name in str(err.value)


def test_the_module_and_config_work_without_sounddevice_and_connect_says_how_to_install():
    code = (
        "import sys; sys.modules['sounddevice'] = None\n"  # as if it were not installed
        "from spectrobot_lerobot import SpectrobotCamera, SpectrobotCameraConfig\n"
        "from spectrobot_lerobot.sources.soundcard import SoundcardSourceConfig\n"
        "cam = SpectrobotCamera(SpectrobotCameraConfig(source=SoundcardSourceConfig(device='USB')))\n"
        "try:\n    cam.connect()\nexcept Exception as exc:\n    print(type(exc).__name__, exc)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True).stdout
    assert "SourceSdkMissingError" in out and "lerobot_camera_spectrobot[soundcard]" in out and "libportaudio2" in out


# ---- the stream clock (pure) ------------------------------------------------------------------------
def test_indices_count_frames_and_ignore_timestamp_jitter():
    clock, rng = StreamClock(48_000), np.random.default_rng(0)
    firsts = [clock.place(480, 100.0 + k * 0.01 + rng.normal(0, 0.003), False) for k in range(200)]
    assert firsts == [480 * k for k in range(200)]


def test_an_overflow_becomes_a_gap_of_its_length_measured_on_the_adc_clock():
    rate, rng = 48_000, np.random.default_rng(1)
    clock = StreamClock(rate)
    t = 7.0
    for _ in range(100):
        clock.place(480, t + rng.normal(0, 0.002), False)  # 2 ms of jitter, as through a sound server
        t += 0.01
    t += 0.25  # the driver lost 12000 frames
    first = clock.place(480, t, True)
    assert abs(first - (100 * 480 + 12_000)) <= 48  # within 1 ms, far below the jitter of one timestamp
    assert (clock.overflows, clock.overflow_samples) == (1, first - 100 * 480)
    assert clock.place(480, t + 0.01, False) == first + 480


def test_an_overflow_without_a_timestamp_is_counted_as_unmeasured():
    clock = StreamClock(48_000)
    assert clock.place(100, 0.0, True) == 0
    assert (clock.overflows, clock.unmeasured_overflows, clock.overflow_samples) == (1, 1, 0)


# ---- real ALSA PCMs ---------------------------------------------------------------------------------------
def _stereo(seconds: float, rate: int) -> np.ndarray:
    n = int(seconds * rate)
    rng = np.random.default_rng(rate)
    return np.stack([rng.uniform(-1, 1, n), np.sin(2 * np.pi * 1_000 * np.arange(n) / rate) * 0.5], 1).astype("<f4")


def _collect(sub, until_index: int, timeout: float = 20.0) -> list:
    blocks, deadline = [], time.monotonic() + timeout
    while (not blocks or blocks[-1].end_index < until_index) and time.monotonic() < deadline:
        blocks += sub.read(timeout=0.2)
    assert blocks and blocks[-1].end_index >= until_index, "the stream stopped early"
    return blocks


@pytest.mark.parametrize("rate", [48_000, 192_000])
def test_a_file_pcm_reaches_the_subscriber_sample_exact_at_its_index(alsa: AlsaHome, rate):
    """ALSA's file plugin delivers a known file unpaced (about 1000x real time): more than the 2 s hand-over
    queue holds, so frames are usually dropped on our side too (how many depends on the machine's load).
    Every block still matches the file at its index: any drop became a gap of exactly its length."""
    samples = _stereo(6.0, rate)  # 3x the 2 s hand-over queue
    alsa.add_file_source("knownfile", samples)
    alsa.refresh()
    cfg = SoundcardSourceConfig(device="knownfile", channel=1, sample_rate=rate, channels=2)
    source = acquire_source(cfg.spec(), SoundcardSource)
    try:
        sub = source.subscribe(1, cfg.channel_options())
        scaled = source.subscribe(1, {"full_scale_v": 2.0})
        assert (sub.unit, scaled.unit, sub.sample_rate) == ("FS", "V", rate)
        blocks = _collect(sub, len(samples))
        stats = source.stats
    finally:
        release_source(source)
    compared = 0
    for block in blocks:
        end = min(block.end_index, len(samples))
        if block.first_index < end:
            np.testing.assert_array_equal(block.data[:end - block.first_index],
                                          samples[block.first_index:end, 1].astype(np.float64))
            compared += end - block.first_index
    gaps = sum(b.first_index - a.end_index for a, b in pairwise(blocks))
    assert compared > rate  # more than a second of the file, sample for sample
    assert gaps <= stats["dropped_samples"] + sub.dropped_samples  # every gap was counted
    assert stats["lost_samples"] == stats["dropped_samples"] and stats["overflows"] == 0
    for block in scaled.read():
        end = min(block.end_index, len(samples))
        if block.first_index < end:  # full_scale_v: volts, the same samples times 2
            np.testing.assert_array_equal(block.data[:end - block.first_index],
                                          2.0 * samples[block.first_index:end, 1].astype(np.float64))


def test_devices_are_found_by_index_name_or_a_unique_part_and_errors_list_them(alsa: AlsaHome):
    alsa.add_file_source("tactileA", _stereo(0.1, 48_000))
    alsa.add_file_source("tactileB", _stereo(0.1, 48_000))
    alsa.refresh()
    sd = portaudio()
    a = resolve_device(sd, "tactileA")
    assert resolve_device(sd, a["index"]) == a == resolve_device(sd, str(a["index"]))
    assert resolve_device(sd, "TACTILEa")["name"] == "tactileA"
    with pytest.raises(SourceConnectionError, match="matches several.*tactileA.*tactileB"):
        resolve_device(sd, "tactile")
    with pytest.raises(SourceConnectionError, match=r"device='Scarlett' matches no input device.*'tactileB' \(128"):
        resolve_device(sd, "Scarlett")


def test_find_lists_each_input_with_channels_and_rates_and_a_valid_snippet(alsa: AlsaHome):
    alsa.add_file_source("piezo", _stereo(0.1, 48_000))
    alsa.refresh()
    found = {e["id"]: e for e in SoundcardSource.find()}
    entry = found["soundcard:piezo"]
    assert entry["channels"] == 128 and {48_000, 96_000, 192_000} <= set(entry["rates"])
    assert "128 input channels" in entry["name"] and "192000" in entry["name"]
    cfg = camera_config({"source": entry["settings"]})
    assert (cfg.source.type, cfg.source.device, cfg.source.channel) == ("soundcard", "piezo", 0)


def test_a_rate_the_device_refuses_fails_connect_with_the_rates_it_accepts(alsa: AlsaHome, pulse_factory):
    pulse = pulse_factory(tone_modules("sink", 48_000, 1_000))
    alsa.add("card", pulse.pcm("sink.monitor"))
    alsa.refresh()
    cam = SpectrobotCamera(SpectrobotCameraConfig(source=SoundcardSourceConfig(device="card", sample_rate=400_000)))
    with pytest.raises(SourceConfigError, match=r"refuses sample_rate=400000.*accepts 44100, 48000.*384000 S/s"):
        cam.connect()
    assert not open_sources()


def test_a_channel_beyond_the_opened_ones_is_refused_with_the_fix(alsa: AlsaHome):
    alsa.add_file_source("mono", _stereo(0.1, 48_000))
    alsa.refresh()
    source = acquire_source(SoundcardSourceConfig(device="mono", channels=2).spec(), SoundcardSource)
    try:
        with pytest.raises(SourceConfigError, match=r"channel=5 is invalid.*opens 2 channel\(s\), 0..1.*has 128"):
            source.subscribe(5)
    finally:
        release_source(source)


# ---- real time, through a sound server --------------------------------------------------------------------
def _tone_row(frame: np.ndarray) -> int:
    return int(np.argmax(frame[:, :, 0].astype(float).mean(axis=1)))


def test_the_camera_shows_a_known_tone_on_its_row(alsa: AlsaHome, pulse_factory):
    pulse = pulse_factory(tone_modules("sink", 48_000, 3_000))
    pulse.hold_latency("sink.monitor")
    alsa.add("card", pulse.pcm("sink.monitor"))
    alsa.refresh()
    cfg = SpectrobotCameraConfig(source=SoundcardSourceConfig(device="card", sample_rate=48_000), n_fft=256,
                                 db_min=-140, db_max=-20)
    cam = SpectrobotCamera(cfg)
    cam.connect()  # waits for a full image history (0.6 s)
    try:
        frame = cam.read()
        info = cam.frame_info
    finally:
        cam.disconnect()
    t = np.arange(int(cfg.spectrogram_settings().history)) / 48_000
    expected = render_spectrogram(0.5 * np.sin(2 * np.pi * 3_000 * t), 48_000.0, n_fft=256, db_min=-140, db_max=-20)
    assert _tone_row(frame) == _tone_row(expected)
    assert frame.shape == (224, 224, 3) and info.lost_samples == 0 and cam.unit == "FS"
    assert info.source_stats["overflows"] == 0 and info.source_stats["sample_rate"] == 48_000


def test_cameras_on_two_channels_share_one_stream(alsa: AlsaHome, pulse_factory):
    pulse = pulse_factory(tone_modules("sink", 48_000, 3_000))
    pulse.hold_latency("sink.monitor")
    alsa.add("card", pulse.pcm("sink.monitor"))
    alsa.refresh()
    cams = [SpectrobotCamera(SpectrobotCameraConfig(source=SoundcardSourceConfig(device="card", channel=ch,
                                                                                 channels=2), n_fft=64))
            for ch in (0, 1)]
    for cam in cams:
        cam.connect()
    try:
        assert open_sources() == {("soundcard", "card"): 2}
        assert all(cam.read().shape == (224, 224, 3) for cam in cams)
    finally:
        for cam in cams:
            cam.disconnect()


def test_an_unplugged_interface_is_noticed_within_a_second_and_reconnect_works(alsa: AlsaHome, pulse_factory):
    """Killing the sound server is what a pulled USB cable looks like to ALSA: the PCM's fds fail."""
    pulse = pulse_factory(tone_modules("sink", 48_000, 3_000))
    pulse.hold_latency("sink.monitor")
    alsa.add("card", pulse.pcm("sink.monitor"))
    alsa.refresh()
    cam = SpectrobotCamera(SpectrobotCameraConfig(source=SoundcardSourceConfig(device="card"), n_fft=64))
    cam.connect()
    try:
        cam.read()
        pulse.kill()
        pulled = time.monotonic()
        with pytest.raises(SourceLostError, match="stopped delivering.*unplugged.*reconnect"):
            while time.monotonic() - pulled < 3.0:
                cam.read_latest(max_age_ms=5_000)
                time.sleep(0.01)
        noticed = time.monotonic() - pulled
        print(f"unplug noticed after {noticed * 1e3:.0f} ms")  # shown with -s
        assert noticed < 1.0
        pulse.start()  # plugged back in
        cam.disconnect()
        cam.connect()
        assert cam.read().shape == (224, 224, 3)
        assert cam.frame_info.lost_samples == 0
    finally:
        if cam.is_connected:
            cam.disconnect()
