"""Stop-all against a controller that falls silent mid-move: one burst, one deadline."""

from __future__ import annotations

import dataclasses
from datetime import datetime

import pytest

from rig.config import load_rig_config
from rig.emulate.clock import StepClock
from rig.errors import DeviceTimeout
from rig.sim import SIMULATED_CONFIG, SimulatedRig

DEADLINE_S = 0.3


def _stamp(line: str) -> float:
    """Seconds since the epoch of a traffic-log line's UTC stamp."""
    return datetime.fromisoformat(line.split()[0].replace("Z", "+00:00")).timestamp()


def test_stop_all_reaches_the_wire_in_one_burst_from_a_silent_controller():
    config = load_rig_config(SIMULATED_CONFIG)
    link = dataclasses.replace(config.mcs, deadline_s=DEADLINE_S, read_timeout_s=0.02)
    with SimulatedRig(dataclasses.replace(config, mcs=link), clock=StepClock(0.01)) as sim:
        rig, emulator, server = sim.rig, sim.mcs_emulator, sim.mcs_server
        rig.initialise()
        rig.mcs.move_position_absolute(13, 10_000_000, 0)
        server.mute = True
        sent_before = len(emulator.commands)
        with pytest.raises(DeviceTimeout):
            rig.move_axis("N", "x", 9000.0)
        lines = rig.mcs.transport.traffic.lines
        fault = next(_stamp(x) for x in lines if " !! timeout" in x)
        unanswered = next(x for x in lines if "15 of 15 unanswered" in x)

        # The first command after the fault timed out; then all 15 stops, nothing in between.
        after = emulator.commands[sent_before:]
        assert after[1:] == [f":S{ch}" for ch in rig.channels]
        stops = [t for t, data in server.received if t >= fault and b":S" in data]
        assert stops, "no stop reached the emulator after the fault"
        # Every stop was on the wire before a single reply deadline had passed ...
        assert stops[-1] - fault < DEADLINE_S
        # ... and the stop-all gave up on the replies after one deadline, not one per channel.
        assert _stamp(unanswered) - fault < 2 * DEADLINE_S
        assert all(ch.status == 0 for ch in emulator.channels)
