"""Frame transfer of Section III.E: grasp points into each gripper's frame (Eqs. 10-11)."""

from __future__ import annotations

import numpy as np

from recon.camera import project, triangulate
from recon.io.calib import Calibration

GRIPPER_OF = {"N": 0, "S": 1}  # frame -> index of the primary point that gripper takes
"""North takes ``primary[0]``, south ``primary[1]``; west takes the secondary point."""


def transfer_points(
    calib: Calibration, points_um: np.ndarray, from_frame: str, to_frame: str
) -> np.ndarray:
    """Map points between manipulator frames through the cameras, Eqs. (10)-(11).

    The points are reprojected with the C1 and C2 matrices of ``from_frame`` (Eq. 10) and
    triangulated with those of ``to_frame`` (Eq. 11).

    Parameters
    ----------
    calib : the calibration holding both frames.
    points_um : (N, 3) points in ``from_frame``.

    Returns
    -------
    (N, 3) the points in ``to_frame``.
    """
    points = np.asarray(points_um, dtype=np.float64).reshape(-1, 3)
    if from_frame == to_frame:
        calib.camera_pair(from_frame)
        return points.copy()
    P1, P2 = calib.camera_pair(from_frame)
    Q1, Q2 = calib.camera_pair(to_frame)
    return triangulate(Q1, Q2, project(P1, points), project(P2, points))


def gripper_targets(
    calib: Calibration, frame: str, primary_um: np.ndarray, secondary_um: np.ndarray
) -> dict[str, np.ndarray]:
    """Return the sensor target of each gripper the calibration has, {frame: (3,)} µm.

    North takes ``primary_um[0]``, south ``primary_um[1]`` and west ``secondary_um``; each
    point is transferred into its gripper's frame (Eqs. 10-11) and the gripper's tool offset is
    subtracted, so that commanding the target puts the closed-jaw centre on the point.

    Parameters
    ----------
    calib : the calibration.
    frame : the frame of the given points.
    primary_um : (2, 3) the primary points (north's first); secondary_um : (3,).
    """
    targets = {}
    for gripper in calib.frames:
        point = secondary_um if gripper == "W" else primary_um[GRIPPER_OF[gripper]]
        moved = transfer_points(calib, point[None, :], frame, gripper)[0]
        targets[gripper] = moved - calib.tool_offset_um(gripper)
    return targets


def stage_axis_um(calib: Calibration, frame: str = "N") -> tuple[np.ndarray, np.ndarray]:
    """Return the calibrated rotary-stage axis in ``frame``: (a point (3,) µm, unit direction)."""
    if calib.stage is None:
        raise ValueError("the calibration has no stage axis")
    ends = np.vstack([calib.stage.point_um, calib.stage.point_um + 1000.0 * calib.stage.direction])
    ends = transfer_points(calib, ends, calib.stage.frame, frame)
    direction = ends[1] - ends[0]
    return ends[0], direction / np.linalg.norm(direction)
