"""Stop-all latency against an MCS that falls silent mid-move: the burst beside one-by-one stops.

Run from the repository root::

    PYTHONPATH=. .venv/bin/python -m scripts.bench_rig [--trials 20] [--deadline-s 0.3]

Each trial serves the MCS emulator on a pseudo-terminal, references the simulated rig, starts
a move of the xy stage, mutes the emulator and asks the rig to move an axis: the first
command times out (the fault, stamped by the driver's traffic log), then ``Rig.guard`` stops
all channels. Measured from the emulator's own arrival stamps of the bytes: fault to the last
``S`` byte on the wire, and fault to the end of the stop-all. The baseline, in the same run,
sends the 15 stops one after another through ``McsController.stop`` (each waits its deadline),
which is what stop-all did before the burst.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import time
from datetime import datetime

from rig.config import load_rig_config
from rig.emulate.clock import StepClock
from rig.errors import DeviceTimeout, RigError
from rig.sim import SIMULATED_CONFIG, SimulatedRig


def _stamp(line: str) -> float:
    return datetime.fromisoformat(line.split()[0].replace("Z", "+00:00")).timestamp()


def trial(deadline_s: float, *, burst: bool) -> tuple[float, float]:
    """One fault; return (fault to last S byte, fault to stop-all's return), seconds."""
    config = load_rig_config(SIMULATED_CONFIG)
    link = dataclasses.replace(config.mcs, deadline_s=deadline_s, read_timeout_s=0.02)
    with SimulatedRig(dataclasses.replace(config, mcs=link), clock=StepClock(0.01)) as sim:
        rig = sim.rig
        rig.initialise()
        rig.mcs.move_position_absolute(13, 10_000_000, 0)
        sim.mcs_server.mute = True
        if burst:
            try:
                rig.move_axis("N", "x", 9000.0)
            except DeviceTimeout:
                returned = time.time()
        else:
            try:
                rig.mcs.position_nm(0)
            except DeviceTimeout:
                for ch in rig.channels:
                    try:
                        rig.mcs.stop(ch)
                    except RigError:
                        pass
                returned = time.time()
        fault = next(_stamp(x) for x in rig.mcs.transport.traffic.lines if " !! timeout" in x)
        time.sleep(0.05)  # let the server stamp the last bytes
        stops = [t for t, data in sim.mcs_server.received if t >= fault and b":S" in data]
        return stops[-1] - fault, returned - fault


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--trials", type=int, default=20, help="faults per variant")
    parser.add_argument("--deadline-s", type=float, default=0.3, help="MCS deadline per command")
    args = parser.parse_args()
    print(f"load average at start: {os.getloadavg()[0]:.2f}")
    rows = []
    for name, burst, n in (("burst (Rig.guard)", True, args.trials), ("one by one", False, 3)):
        wire, ret = zip(*(trial(args.deadline_s, burst=burst) for _ in range(n)), strict=True)
        rows.append((name, n, wire, ret))
    print(f"\ndeadline {args.deadline_s} s per command, 15 channels")
    print(
        "| stop-all | trials | fault to last S byte ms: median, max | fault to return ms: median |"
    )
    print("| --- | --- | --- | --- |")
    for name, n, wire, ret in rows:
        print(
            f"| {name} | {n} | {1000 * statistics.median(wire):.1f}, {1000 * max(wire):.1f}"
            f" | {1000 * statistics.median(ret):.0f} |"
        )
    print(f"load average at end: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
