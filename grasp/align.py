"""Alignment of Section III.E: the stage turn of Eqs. (8)-(9) and its effect on the bond."""

from __future__ import annotations

import numpy as np

from grasp.geometry import line_angle_between_rad
from recon.camera import project
from recon.errors import InputError


def alpha0_rad(primary_xy_um: np.ndarray) -> float:
    """Return α0, the turn making the line through the primaries parallel to y, in [-π/2, π/2).

    Counter-clockwise positive seen from above (about +z).

    Parameters
    ----------
    primary_xy_um : (2, 2) xy coordinates of the two primary points.
    """
    d = primary_xy_um[1] - primary_xy_um[0]
    psi = np.arctan2(d[1], d[0])
    return float(np.mod(np.pi / 2 - psi + np.pi / 2, np.pi) - np.pi / 2)


def rotation_z(angle_rad: float) -> np.ndarray:
    """Return the (3, 3) counter-clockwise rotation about +z."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def alignment_angle_rad(primary_xy_um: np.ndarray, secondary_xy_um: np.ndarray) -> float:
    """Return the stage turn α of Eq. (9), in [-π, π).

    After turning by α the line through the primaries is parallel to y and the secondary lies
    on its -x side (the west gripper's): Eq. (8) turns the points by α0, and Eq. (9) adds half
    a turn when the secondary ends up on the +x side.

    Parameters
    ----------
    primary_xy_um : (2, 2) xy of the primary points; secondary_xy_um : (2,) of the secondary.
    """
    a0 = alpha0_rad(primary_xy_um)
    R = rotation_z(a0)[:2, :2]
    x_p = float(np.mean((primary_xy_um @ R.T)[:, 0]))
    x_s = float((R @ secondary_xy_um)[0])
    if x_s < x_p:
        return a0
    return a0 + np.pi if a0 < 0 else a0 - np.pi


def jaw_misalign_rad(section_rad: np.ndarray, turn_rad: float) -> np.ndarray:
    """Return the angle between each grasp section and its gripper's jaws after a turn, (3,).

    The north and south jaws hold a fibre running along frame N's y, the west jaws one along x
    (docs/runs.md); sections are undirected lines, so the angles lie in [0, π/2].

    Parameters
    ----------
    section_rad : (3,) xy directions in frame N of the north's, south's and west's sections.
    turn_rad : the stage turn, counter-clockwise seen from above.
    """
    turned = np.asarray(section_rad, dtype=np.float64) + turn_rad
    return line_angle_between_rad(turned, np.array([np.pi / 2, np.pi / 2, 0.0]))


def aligned_turn_rad(alpha_rad: float, section_rad: np.ndarray) -> float:
    """Return Eq. (9)'s turn corrected to minimise the largest of `jaw_misalign_rad`.

    Each section's direction is mapped to the direction its jaws want after the turn (a
    primary's as it is, the secondary's turned by a right angle, since the west jaws are at
    right angles to the others); the three then lie on a circle of period π, and the turn that
    brings the middle of the shortest arc holding all three onto y leaves each within half
    that arc of its jaws, the least worst angle any turn gives. Of the turns doing so (half a
    turn apart) the one nearest ``alpha_rad`` is returned, which keeps Eq. (9)'s choice of the
    secondary's side; with Condition 5 holding the correction is at most γ.

    Parameters
    ----------
    alpha_rad : Eq. (9)'s turn (`alignment_angle_rad`).
    section_rad : (3,) xy directions in frame N of the sections of the two primaries and the
        secondary.
    """
    offset = np.array([0.0, 0.0, np.pi / 2])
    wanted = np.sort(np.mod(np.asarray(section_rad, dtype=np.float64) + offset, np.pi))
    gaps = np.diff(np.r_[wanted, wanted[0] + np.pi])
    k = int(np.argmax(gaps))
    middle = wanted[(k + 1) % 3] + (np.pi - gaps[k]) / 2
    correction = np.mod(np.pi / 2 - middle - alpha_rad + np.pi / 2, np.pi) - np.pi / 2
    return float(alpha_rad + correction)


def least_squares_turn_rad(alpha_rad: float, section_rad: np.ndarray) -> float:
    """Return Eq. (9)'s turn corrected to minimise the sum of the squared `jaw_misalign_rad`.

    After ``alpha_rad`` each section lies at a signed angle to the direction its jaws want (a
    primary's to y, the secondary's to x); a further turn by c changes every one by c, so the
    sum of their squares is least at c = minus their mean, and the angles left are their
    deviations from that mean. This is the turn of least slip where a grip's slip chance grows
    with the square of its angle (docs/runs.md). The signed angles are taken in [-π/2, π/2),
    so with each within 45 degrees of its jaws (Condition 5 with γ < 45) the mean is the
    circular one and the correction is at most the largest of them: Eq. (9)'s choice of the
    secondary's side stands.

    Parameters
    ----------
    alpha_rad : Eq. (9)'s turn (`alignment_angle_rad`).
    section_rad : (3,) xy directions in frame N of the sections of the two primaries (N's and
        S's) and the secondary (W's).
    """
    wanted = np.array([np.pi / 2, np.pi / 2, 0.0])
    turned = np.asarray(section_rad, dtype=np.float64) + alpha_rad - wanted
    signed = np.mod(turned + np.pi / 2, np.pi) - np.pi / 2
    return float(alpha_rad - signed.mean())


def turn_points(
    points_um: np.ndarray, alpha_rad: float, axis_point_um: np.ndarray, axis_dir: np.ndarray
) -> np.ndarray:
    """Turn points by ``alpha_rad`` about an axis (right-handed about ``axis_dir``), (N, 3).

    This models the rotary stage carrying the sample: with the stage axis pointing up, a
    positive angle is counter-clockwise seen from above.
    """
    u = np.asarray(axis_dir, dtype=np.float64)
    u = u / np.linalg.norm(u)
    K = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
    R = np.eye(3) + np.sin(alpha_rad) * K + (1.0 - np.cos(alpha_rad)) * (K @ K)
    p = np.asarray(points_um, dtype=np.float64).reshape(-1, 3) - axis_point_um
    return p @ R.T + axis_point_um


def centring_shift_um(
    points_um: np.ndarray, axis_point_um: np.ndarray, axis_dir: np.ndarray
) -> np.ndarray:
    """Return the xy-stage move (dx, dy, 0) putting the bond's centre on the stage axis, (3,) µm.

    The centre is the middle of the points' xy bounding box at their mean height; the move is
    in the points' xy plane (the xy stage's, frame N of ``stage_move``) and ends on the axis
    where it crosses that height, so the bond then stays within its own radius of the axis
    whatever the turn.
    """
    points = np.asarray(points_um, dtype=np.float64).reshape(-1, 3)
    centre = np.r_[(points[:, :2].min(axis=0) + points[:, :2].max(axis=0)) / 2, points[:, 2].mean()]
    u = np.asarray(axis_dir, dtype=np.float64)
    u = u / np.linalg.norm(u)
    if abs(u[2]) < 0.5:
        raise InputError(
            None, f"expected an axis near vertical to centre in xy, got {u.tolist()}",
            key="stage.axis_dir",
        )  # fmt: skip
    on_axis = axis_point_um + u * (centre[2] - axis_point_um[2]) / u[2]
    return np.r_[on_axis[:2] - centre[:2], 0.0]


def apply_stage_move(
    points_um: np.ndarray,
    xy_shift_um: np.ndarray,
    alpha_rad: float,
    axis_point_um: np.ndarray,
    axis_dir: np.ndarray,
) -> np.ndarray:
    """Return where ``stage_move`` carries frame-N points: X -> R(X + s), s = (dx, dy, 0), (N, 3).

    The xy stage carries the sample by ``xy_shift_um`` first; the rotary axis stays fixed in
    frame N, and R turns by ``alpha_rad`` about it (FORMATS.md, ``stage_move``).
    """
    s = np.r_[np.asarray(xy_shift_um, dtype=np.float64).reshape(2), 0.0]
    points = np.asarray(points_um, dtype=np.float64).reshape(-1, 3) + s
    return turn_points(points, alpha_rad, axis_point_um, axis_dir)


def in_view(
    P_cameras: tuple[np.ndarray, ...],
    image_size: tuple[int, int],
    points_um: np.ndarray,
    *,
    margin_px: float,
) -> bool:
    """Return whether every point projects at least ``margin_px`` inside every camera's image.

    Parameters
    ----------
    P_cameras : (3, 4) camera matrices of the points' frame.
    image_size : (width, height) px.
    points_um : (N, 3) points.
    """
    width, height = image_size
    for P in P_cameras:
        m = project(P, points_um)
        inside = (
            (m[:, 0] >= margin_px)
            & (m[:, 0] <= width - 1 - margin_px)
            & (m[:, 1] >= margin_px)
            & (m[:, 1] <= height - 1 - margin_px)
        )
        if not np.all(inside):
            return False
    return True
