"""A short rehearsal on the simulated rig whose traffic log a person can read."""

from __future__ import annotations

from pathlib import Path

from rig.sim import SimulatedRig
from rig.transport import TrafficLog


def record_demo(log_path: str | Path) -> Path:
    """Reference, move N one axis at a time, close and open its gripper, turn the stage, zoom.

    Writes the timestamped traffic of the session to ``log_path`` and returns it.
    """
    path = Path(log_path)
    path.unlink(missing_ok=True)
    traffic = TrafficLog(path)
    try:
        with SimulatedRig(traffic=traffic) as sim:
            rig = sim.rig
            rig.initialise()
            rig.move_manipulator("N", (6200.0, 6100.0, 5800.0))
            rig.close_grippers(["N"])
            rig.open_grippers(["N"])
            rig.rotate_stage(0.31)
            rig.zoom_to(2.0)
    finally:
        traffic.close()
    return path
