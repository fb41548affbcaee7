"""Check from a run log alone where each jaw centre was relative to the true fibres at closing.

Uses only the log's ``grip`` records, the dataset's ``calib.json`` (tool offsets, frames, stage
axis) and the bond's ``truth.json``, as anyone can: the jaw centre is the sensor reading plus
the tool offset, carried into frame N through the cameras (Eqs. 10-11); the fibres are the
truth's carried by the logged sample pose, X -> R(X + s) (FORMATS.md, ``stage_move``), with R
built here from the axis-angle form, independently of the simulator's code.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from grasp.transfer import transfer_points
from recon.io.calib import Calibration
from recon.io.runlog import RunLog
from recon.io.truth import Truth


@dataclass(frozen=True)
class JawErrors:
    """Distance of each jaw centre to the fibre it should hold, at closing, µm."""

    error_um: dict[str, float]  # N, S: to the primary fibre; W: to the secondary
    primary: str  # the truth fibre N and S were on (the nearer to both)
    secondary: str

    @property
    def worst_um(self) -> float:
        """The largest of the three."""
        return max(self.error_um.values())


def _distance_to_polyline(p: np.ndarray, line: np.ndarray) -> float:
    a, b = line[:-1], line[1:]
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.maximum((ab * ab).sum(1), 1e-12), 0, 1)
    return float(np.min(np.linalg.norm(a + t[:, None] * ab - p, axis=1)))


def closings(log: RunLog) -> list[dict[str, dict]]:
    """The ``grip`` records of each closing of a run, per gripper, in order.

    A re-grip after a slip starts with an ``attempt`` record: the grips before the first such
    record are the first closing's, and so on (docs/formats.md).
    """
    out: list[dict[str, dict]] = [{}]
    for record in log.records:
        if record["event"] == "attempt":
            out.append({})
        elif record["event"] == "grip":
            out[-1][record["gripper"]] = record
    return [c for c in out if c]


def jaw_errors(
    log: RunLog, calib: Calibration, truth: Truth, *, closing: int = -1
) -> JawErrors | None:
    """The jaw errors at one closing of the run (default the last; 0 the first), or None when
    the log holds no complete closing there."""
    done = closings(log)
    if not done or not -len(done) <= closing < len(done):
        return None
    grips = done[closing]
    if set(grips) != {"N", "S", "W"}:
        return None
    if calib.stage is None:
        raise ValueError("checking a run needs the calibration's stage axis")
    # The axis in frame N, through the cameras like every other frame change.
    ends = np.vstack([calib.stage.point_um, calib.stage.point_um + 1000.0 * calib.stage.direction])
    ends = transfer_points(calib, ends, calib.stage.frame, "N")
    a, u = ends[0], (ends[1] - ends[0]) / np.linalg.norm(ends[1] - ends[0])
    pose = grips["N"]
    s = np.r_[np.asarray(pose["sample_shift_um"], float), 0.0]
    R = Rotation.from_rotvec(u * float(pose["sample_turn_rad"])).as_matrix()
    fibres = {}
    for name, f in truth.fibers.items():
        x = f.centerline_um if truth.frame == "N" else transfer_points(
            calib, f.centerline_um, truth.frame, "N"
        )  # fmt: skip
        fibres[name] = (x + s - a) @ R.T + a
    jaws = {
        g: transfer_points(
            calib, (np.asarray(r["sensor_um"], float) + calib.tool_offset_um(g))[None], g, "N"
        )[0]
        for g, r in grips.items()
    }
    two = ("A", "B")
    primary = min(two, key=lambda n: sum(_distance_to_polyline(jaws[g], fibres[n]) for g in "NS"))
    secondary = two[1 - two.index(primary)]
    errors = {
        "N": _distance_to_polyline(jaws["N"], fibres[primary]),
        "S": _distance_to_polyline(jaws["S"], fibres[primary]),
        "W": _distance_to_polyline(jaws["W"], fibres[secondary]),
    }
    return JawErrors(errors, primary, secondary)
