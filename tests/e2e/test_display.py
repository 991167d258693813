"""Live display: a stock `lerobot-record` run with `--display_data=true` sends the tactile spectrogram to a
rerun server (a real `rerun` process, recording to a file instead of a viewer), and what arrived is the
image the dataset holds, on the venv's LeRobot 0.6.1 and again on LeRobot 0.7.x (scripts/lerobot07.sh's
overlay). Each run is a job of the session's lane (tests/conftest.py): this file, run as a script, makes
it; the test reads what it left."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

BIN = Path(sys.executable).parent


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for_port(port: int, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.1)
    raise TimeoutError(f"rerun did not listen on 127.0.0.1:{port} within {timeout} s")


def received_tactile_images(rrd: Path) -> list[np.ndarray]:
    """Every /observation.tactile image in a rerun recording file, decoded (LeRobot sends JPEG over the network)."""
    import io
    import warnings

    from PIL import Image
    from rerun.experimental import RrdReader

    images = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a file written by `rerun --save` has no footer: read as a stream
        chunks = list(RrdReader(rrd).stream())
    for chunk in chunks:
        if chunk.entity_path != "/observation.tactile":
            continue
        batch = chunk.to_record_batch()
        assert "EncodedImage:blob" in batch.schema.names, batch.schema.names
        for cell in batch.column("EncodedImage:blob").to_pylist():
            if cell:
                images.append(np.asarray(Image.open(io.BytesIO(bytes(cell[0]))).convert("RGB")))
    return images


def display_run(work: Path) -> None:
    """A rerun server saving what it receives to work/display.rrd, and one stock lerobot-record episode with
    the display on, into work/dataset; the server stopped. Prints the LeRobot version that ran it. Exits
    non-zero (its stderr says why) on failure."""
    from importlib.metadata import version

    print(f"lerobot {version('lerobot')}")  # lerobot-record below runs in this process's environment
    port = free_port()
    viewer = subprocess.Popen([str(BIN / "rerun"), "--bind", "127.0.0.1", "--port", str(port), "--save",
                               str(work / "display.rrd")], stdout=subprocess.DEVNULL, start_new_session=True)
    try:
        wait_for_port(port, 30)
        out = subprocess.run(
            [str(BIN / "lerobot-record"), "--robot.type=spectrobot_sim_so101",
             "--robot.cameras={tactile: {type: spectrobot, source: {type: sim_world}}}",
             "--teleop.type=spectrobot_sim_expert", "--dataset.repo_id=local/display",
             f"--dataset.root={work / 'dataset'}", "--dataset.push_to_hub=false", "--dataset.single_task=t",
             "--dataset.num_episodes=1", "--dataset.episode_time_s=2", "--dataset.reset_time_s=0", "--dataset.fps=30",
             "--dataset.rgb_encoder.vcodec=h264", "--dataset.rgb_encoder.crf=0",
             "--dataset.rgb_encoder.pix_fmt=yuvj444p", "--play_sounds=false", "--display_data=true",
             "--display_ip=127.0.0.1", f"--display_port={port}"],
            capture_output=True, text=True, timeout=300)
        if out.returncode != 0:
            sys.exit(f"lerobot-record failed ({out.returncode}):\n{out.stderr[-3000:]}")
        time.sleep(1.0)  # the server writes what it received
    finally:
        os.killpg(viewer.pid, signal.SIGINT)
        try:
            viewer.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(viewer.pid, signal.SIGKILL)
            viewer.wait(5)


LANE_JOBS = {  # both in the lane: they record in real time (tests/conftest.py SIDE_JOBS)
    f"display_run_{v}": lambda work, v=v: {"argv": [sys.executable, __file__, str(work)], "timeout": 400,
                                           "lerobot07": v == "lerobot07"} for v in ("lerobot06", "lerobot07")}


@pytest.mark.slow
@pytest.mark.timeout(600)
@pytest.mark.parametrize("version", ["lerobot06", "lerobot07"])
def test_a_record_run_with_display_on_sends_the_tactile_image_to_rerun(lane, version):
    from lerobot.datasets import LeRobotDataset

    if version == "lerobot07":
        from system_parts import require_lerobot07

        require_lerobot07()
    job = lane[f"display_run_{version}"]
    ran = job.output().splitlines()[0]  # it succeeded
    assert ran.startswith({"lerobot06": "lerobot 0.6.", "lerobot07": "lerobot 0.7."}[version]), ran
    received = received_tactile_images(job.work / "display.rrd")
    dataset = LeRobotDataset("local/display", root=job.work / "dataset")
    stored = [np.round(dataset[i]["observation.images.tactile"].numpy().transpose(1, 2, 0) * 255).astype(np.int16)
              for i in range(dataset.meta.total_frames)]
    assert len(received) >= 0.75 * len(stored), (len(received), len(stored))
    for image in received[:: max(1, len(received) // 10)]:
        assert image.shape == (224, 224, 3)
        # the real spectrogram, not a placeholder: some stored frame matches it to JPEG precision
        best = min(np.abs(image.astype(np.int16) - frame).mean() for frame in stored)
        assert best < 3.0, best
        assert image.std() > 5


if __name__ == "__main__":
    display_run(Path(sys.argv[1]))
