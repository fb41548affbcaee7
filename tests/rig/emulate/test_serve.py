"""Fault injection: seeded dropped, delayed and corrupted replies from the MCS emulator.

The driver must never report a position it was not told, and never command a move after an
unanswered one without first re-reading the position.
"""

from __future__ import annotations

import random

import pytest

from rig.emulate.clock import StepClock
from rig.emulate.mcs import McsEmulator, platform_channels
from rig.emulate.serve import EmulatorServer, FaultInjector
from rig.errors import TransportError
from rig.mcs import LinearAxis, McsController, parse_reply
from rig.transport import Transport


@pytest.mark.parametrize("seed", [11, 12])
def test_driver_under_random_reply_faults(seed):
    emulator = McsEmulator(platform_channels(), StepClock(0.05))
    faults = FaultInjector(seed=seed, p_drop=0.015, p_delay=0.015, p_corrupt=0.015, delay_s=0.08)
    server = EmulatorServer.on_pty(emulator, faults=faults)
    transport = Transport(server.url, read_timeout_s=0.01, deadline_s=0.05)
    mcs = McsController(transport, poll_interval_s=0.0)
    axis = LinearAxis(mcs, 0, min_um=500.0, max_um=11500.0, speed_um_s=5000.0)
    rng = random.Random(seed)
    reported: list[int] = []
    failures = 0
    try:
        # Run until the faults have hit at least three moves (timing decides which replies the
        # seeded draws land on), within a bound.
        for i in range(400):
            unanswered_moves = sum(
                req.startswith(b":MPA0,") and kind != "ok" for req, kind in list(faults.outcomes)
            )
            if i >= 60 and unanswered_moves >= 3:
                break
            try:
                if not reported:
                    axis.reference()
                reported.append(round(axis.move_to(round(rng.uniform(1000, 11000), 3)) * 1000))
                reported.append(round(axis.position() * 1000))
            except TransportError:
                failures += 1
    finally:
        transport.close()
        server.stop()

    # Told: every GP0 reply that reached the host intact, on time or late.
    intact = faults.delivered + [(f.request, f.reply) for f in faults.faults if f.kind == "delay"]
    told = {parse_reply(rep.decode().strip())[1][1] for req, rep in intact if req == b":GP0"}
    assert reported and set(reported) <= told

    moves = [i for i, (req, _) in enumerate(faults.outcomes) if req.startswith(b":MPA0,")]
    unanswered = [i for i in moves if faults.outcomes[i][1] != "ok"]
    assert unanswered, "the seed produced no unanswered move: the check below would be empty"
    for i in unanswered:
        later = [j for j in moves if j > i]
        if later:
            between = faults.outcomes[i + 1 : later[0]]
            assert (b":GP0", "ok") in between, f"move {i} unanswered, move {later[0]} sent blind"
    assert failures > 0
    assert {f.kind for f in faults.faults} == {"drop", "delay", "corrupt"}
