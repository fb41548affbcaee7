"""One camera matrix per sweep image, in the frame of the bond at angle 0."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from recon.errors import FormatError
from recon.io.calib import CAMERAS, Calibration


@dataclass(frozen=True)
class SweepView:
    """One image of a sweep: which camera, at which stage turn, and its matrix."""

    camera: str  # "C1" or "C2"
    angle_rad: float  # stage turn, counter-clockwise seen from above
    P: np.ndarray  # (3, 4): a point X of the bond at angle 0 is seen at P @ [X, 1]


def turn_matrix(angle_rad: float, axis_point_um: np.ndarray, axis_dir: np.ndarray) -> np.ndarray:
    """The (4, 4) rigid motion of the rotary stage turning by ``angle_rad`` (Rodrigues)."""
    u = np.asarray(axis_dir, dtype=np.float64)
    u = u / np.linalg.norm(u)
    K = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
    R = np.eye(3) + np.sin(angle_rad) * K + (1.0 - np.cos(angle_rad)) * (K @ K)
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = axis_point_um - R @ axis_point_um
    return T


def sweep_views(calib: Calibration, frame: str, angles_rad: np.ndarray) -> list[SweepView]:
    """Both cameras at every angle: ``P_c(angle) = P_c T(angle)``, C1 and C2 per angle.

    Raises
    ------
    FormatError
        The calibration has no stage axis, or its axis is in another frame than ``frame``.
    """
    stage = calib.stage
    if stage is None:
        raise FormatError(calib.source, "a sweep needs the rotary stage's axis", key="stage")
    if stage.frame != frame:
        raise FormatError(
            calib.source, f"the stage axis is in frame {stage.frame}, not {frame}", key="stage"
        )
    views = []
    for angle in np.asarray(angles_rad, dtype=np.float64):
        T = turn_matrix(float(angle), stage.point_um, stage.direction)
        for camera in CAMERAS:
            views.append(SweepView(camera, float(angle), calib.P[camera][frame] @ T))
    return views
