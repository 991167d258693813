"""Fixtures for the openDAQ tests: a real openDAQ server process, started and stopped by each fixture.

Every process here that creates an openDAQ Instance (this pytest process and the servers it starts)
must run in a private network namespace, see opendaq_netns.py; `private_netns` refuses to go on otherwise.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from opendaq_netns import WRAPPER, in_private_netns
from opendaq_server import OpenDAQServer
from system_parts import OPENDAQ, require_module


@pytest.fixture(scope="session", autouse=True)
def opendaq_sdk() -> None:
    require_module(*OPENDAQ)  # a skip here, a failure in CI


@pytest.fixture(scope="session")
def private_netns() -> None:
    if not in_private_netns():
        pytest.fail("openDAQ tests create openDAQ Instances, whose mDNS discovery must not leave this machine: "
                    f"run pytest inside a private network namespace:\n  {WRAPPER}", pytrace=False)


def _server(port: int, *args: str) -> Iterator[OpenDAQServer]:
    from spectrobot_lerobot.sources.opendaq_pool import close_idle_devices

    server = OpenDAQServer(port, *args).start()
    try:
        yield server
    finally:
        server.stop()
        close_idle_devices(server.connection)  # the connection kept for reuse goes with its server


@pytest.fixture(scope="module")
def server_20k(private_netns: None) -> Iterator[OpenDAQServer]:
    """Reference device at 20 kS/s (sines of 2 kHz, amplitude 0.1) + PySine 3 kHz, amplitude 1."""
    yield from _server(7420, "--rate", "20000", "--frequency", "2000", "--amplitude", "0.1",
                       "--py-rate", "20000", "--py-frequency", "3000", "--py-amplitude", "1.0")


@pytest.fixture(scope="module")
def server_200k(private_netns: None) -> Iterator[OpenDAQServer]:
    """Reference device at 200 kS/s, sines of 9 kHz (its maximum is 10 kHz); PySine at 200 kS/s, 61 kHz."""
    yield from _server(7421, "--rate", "200000", "--frequency", "9000", "--amplitude", "1.0",
                       "--py-rate", "200000", "--py-frequency", "61000", "--py-amplitude", "1.0")


@pytest.fixture
def fresh_server(private_netns: None) -> Iterator[OpenDAQServer]:
    """A server of its own for tests that change it, kill it or restart it."""
    yield from _server(7422, "--rate", "20000", "--py-rate", "20000", "--py-frequency", "3000")
