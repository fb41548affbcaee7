"""Shared fixtures: emulators served on real ptys / TCP ports, and (command, reply) checking."""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Iterator, Sequence

import pytest
import serial

from rig.emulate.clock import StepClock
from rig.emulate.mcs import McsEmulator, platform_channels
from rig.emulate.serve import EmulatorServer
from rig.mcs import McsController
from rig.transport import Transport


def check_pairs(port: serial.SerialBase, pairs: Sequence[tuple[bytes, bytes]]) -> None:
    """Send each request and compare the reply; fail on any mismatch or pair left over."""
    remaining = deque(pairs)
    port.timeout = 1.0
    while remaining:
        request, expected = remaining[0]
        port.write(request)
        got = port.read_until(b"\n") if expected.endswith(b"\n") else port.read(len(expected))
        assert got == expected, f"{request!r}: expected {expected!r}, got {got!r}"
        remaining.popleft()
    time.sleep(0.05)
    waiting = port.in_waiting  # type: ignore[attr-defined]
    assert waiting == 0, f"unexpected extra bytes {port.read(waiting)!r}"


@pytest.fixture
def mcs_emulator() -> McsEmulator:
    """An MCS emulator of the simulated platform's 15 channels on a 5 ms-per-command clock."""
    return McsEmulator(platform_channels(), StepClock(0.005))


@pytest.fixture
def mcs_server(mcs_emulator: McsEmulator) -> Iterator[EmulatorServer]:
    """The MCS emulator on a pseudo-terminal."""
    with EmulatorServer.on_pty(mcs_emulator) as server:
        yield server


@pytest.fixture
def mcs(mcs_server: EmulatorServer) -> Iterator[McsController]:
    """The driver on the emulator's pty (deadline 0.3 s per command)."""
    transport = Transport(mcs_server.url, name="mcs", read_timeout_s=0.05, deadline_s=0.3)
    controller = McsController(transport, poll_interval_s=0.002)
    controller.set_synchronous()
    yield controller
    transport.close()
