"""Compare a solved calibration with a reference one (the truth of a synthetic rig)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from recon.camera import project, triangulate
from recon.io.calib import CAMERAS, Calibration


@dataclass(frozen=True)
class FrameComparison:
    """How far one frame's solved matrices are from the reference on held-out points."""

    frame: str
    reprojection_rms_px: dict[str, float]  # camera -> RMS of solved vs reference projection
    triangulation_rms_um: float  # reference pixels triangulated with the solved matrices
    triangulation_max_um: float


@dataclass(frozen=True)
class CalibrationComparison:
    """Held-out agreement of two calibrations, per frame, plus t_c and the stage axis."""

    frames: tuple[FrameComparison, ...]
    t_c_error_px: float
    axis_point_error_um: float | None  # distance of the solved axis point from the reference axis
    axis_angle_error_deg: float | None


def held_out_points(
    reference: Calibration, frame: str, rng: np.random.Generator, *, n: int = 300
) -> np.ndarray:
    """Draw (n, 3) points in ``frame`` through the working volume of the reference calibration.

    The volume is a 3.6 mm square about the stage axis, from the sample plane to 1.5 mm above
    it; points are built in the stage axis's frame and carried into ``frame`` through the
    reference matrices (pixels of both cameras triangulated with the other frame's matrices).
    """
    if reference.stage is None:
        raise ValueError("the reference calibration has no stage axis to centre the volume on")
    axis = reference.stage
    e1 = np.cross(axis.direction, [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis.direction, e1)
    a, b = rng.uniform(-1800, 1800, (2, n))
    h = rng.uniform(0, 1500, n)
    points = axis.point_um + np.outer(a, e1) + np.outer(b, e2) + np.outer(h, axis.direction)
    if frame == axis.frame:
        return points
    P1, P2 = reference.camera_pair(axis.frame)
    Q1, Q2 = reference.camera_pair(frame)
    return triangulate(Q1, Q2, project(P1, points), project(P2, points))


def compare_calibrations(
    solved: Calibration, reference: Calibration, *, seed: int = 0, n: int = 300
) -> CalibrationComparison:
    """Measure the solved calibration against the reference on held-out points (Eq. 1, 4)."""
    rng = np.random.default_rng(seed)
    frames = []
    for frame in solved.frames:
        if frame not in reference.frames:
            continue
        X = held_out_points(reference, frame, rng, n=n)
        rms = {
            cam: _rms(project(solved.P[cam][frame], X) - project(reference.P[cam][frame], X))
            for cam in CAMERAS
        }
        R1, R2 = reference.camera_pair(frame)
        S1, S2 = solved.camera_pair(frame)
        err = np.linalg.norm(triangulate(S1, S2, project(R1, X), project(R2, X)) - X, axis=1)
        frames.append(
            FrameComparison(
                frame=frame,
                reprojection_rms_px=rms,
                triangulation_rms_um=_rms(err[:, None]),
                triangulation_max_um=float(err.max()),
            )
        )
    point_err = angle_err = None
    if solved.stage is not None and reference.stage is not None:
        ref, got = reference.stage, solved.stage
        if got.frame == ref.frame:
            offset = got.point_um - ref.point_um
            point_err = float(np.linalg.norm(offset - (offset @ ref.direction) * ref.direction))
            cos = np.clip(got.direction @ ref.direction, -1.0, 1.0)
            angle_err = float(np.degrees(np.arccos(cos)))
    return CalibrationComparison(
        frames=tuple(frames),
        t_c_error_px=float(np.linalg.norm(solved.t_c_px - reference.t_c_px)),
        axis_point_error_um=point_err,
        axis_angle_error_deg=angle_err,
    )


def _rms(residuals: np.ndarray) -> float:
    """Root mean square of the lengths of (N, d) residual vectors."""
    return float(np.sqrt(np.mean(np.sum(residuals**2, axis=1))))


def cameras_mirrored(solved: Calibration, reference: Calibration) -> bool:
    """Whether the solved C1 and C2 are the reference's C2 and C1 (names swapped).

    Sample-plane points of the reference's central field (a pixel ``m`` of C1 and ``m - t_c``
    of C2, triangulated with the reference) are projected by both calibrations of the first
    frame they share: mirrored when the solved cameras land nearer the other camera's pixels.
    """
    frame = next((f for f in solved.frames if f in reference.frames), None)
    if frame is None:
        return False
    R1, R2 = reference.camera_pair(frame)
    S1, S2 = solved.camera_pair(frame)
    width, height = reference.image_size
    u, v = np.meshgrid(np.linspace(0.25, 0.75, 5) * width, np.linspace(0.25, 0.75, 5) * height)
    m1 = np.c_[u.ravel(), v.ravel()]
    X = triangulate(R1, R2, m1, m1 - reference.t_c_px)
    same = _rms(project(S1, X) - project(R1, X)) + _rms(project(S2, X) - project(R2, X))
    swapped = _rms(project(S1, X) - project(R2, X)) + _rms(project(S2, X) - project(R1, X))
    return swapped < same
