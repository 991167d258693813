"""spectrobot-listen: hear the tactile sensor while you teleoperate.

Plays a camera's source live to an audio output (listen.py's `Listener`, with the chain of dsp/sonify.py):
a band-pass, an optional frequency shift or division that brings an ultrasonic band down into hearing,
resampling to the output's rate, and a gain. It takes the same camera settings as the recording
(`--camera.source.type=soundcard --camera.source.device=...`) and subscribes to the camera's shared source
connection; run on its own, it opens the device like a camera would.

    spectrobot-listen --camera.source.type=soundcard --camera.source.device="USB Audio" --gain_db=20
    spectrobot-listen --camera.source.type=soundcard --camera.source.sample_rate=192000 \\
        --band_low=25000 --band_high=45000 --shift_hz=24000       # 25-45 kHz played as 1-21 kHz
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

from ..checks import number_problem
from ..config import SpectrobotCameraConfig
from ..listen import NAME, Listener, ListenSettings
from .common import parse_config, run_tool

PROG = NAME


@dataclass(kw_only=True)
class ListenConfig(ListenSettings):
    """What to play and how; `camera` is the tactile camera as in the recording's --robot.cameras."""

    camera: SpectrobotCameraConfig = field(default_factory=SpectrobotCameraConfig)
    seconds: float | None = None  # stop after this long; None: until Ctrl-C

    error_prefix: ClassVar[str] = "Invalid listen settings: "

    @property
    def band(self) -> tuple[float, float]:
        return self.camera.listen_band(self)

    def problems(self) -> list[str]:
        problems = super().problems()
        if self.seconds is not None and (msg := number_problem("seconds", self.seconds, 0, low_open=True,
                                                               unit="s")) is not None:
            problems.append(msg)
        return problems or self.camera.listen_problems(self)

    def listener(self) -> Listener:
        return Listener(self, self.camera.source, self.camera.channel_list[0], self.band)


def main(argv: list[str] | None = None) -> None:
    def body() -> int:
        cfg = parse_config(ListenConfig, argv)
        listener = cfg.listener()
        listener.start()
        low, high = cfg.band
        print(f"{PROG}: playing {cfg.camera.source.type} {cfg.camera.source.spec().address!r} channel "
              f"{cfg.camera.channel_list[0]!r}, {low:g}-{high:g} Hz"
              f"{f' shifted down {cfg.shift_hz:g} Hz' if cfg.shift_hz else ''}"
              f"{f' divided by {cfg.divide}' if cfg.divide > 1 else ''}, gain {cfg.gain_db:+g} dB, to "
              f"{cfg.output!r} at {cfg.output_rate:g} S/s; Ctrl-C stops", flush=True)
        try:
            listener.wait(cfg.seconds)
        finally:
            listener.stop()
            stats = listener.stats
            print(f"{PROG}: played {stats['played_s']:.1f} s; {stats['filled_samples']} lost samples played as "
                  f"silence, {stats['underflows']} output underflows, {stats['clipped']} clipped samples"
                  + (" (lower gain_db)" if stats["clipped"] else "")
                  + (f"; {stats['nonfinite']} NaN/inf samples played as silence" if stats["nonfinite"] else "")
                  + (f"; the output failed {listener.output_losses} time(s)" if listener.output_losses else ""))
        if listener.error is not None:
            raise listener.error
        return 0

    run_tool(PROG, body)


if __name__ == "__main__":
    main()
