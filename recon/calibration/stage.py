"""The rotary stage's axis and the C1 -> C2 translation t_c, from a test target."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from recon.errors import InputError

#: Fewest angles a target point must be seen at for its circle (three fix a circle exactly).
MIN_CIRCLE_ANGLES = 4


@dataclass(frozen=True)
class Circle3D:
    """A circle in space fitted to the positions of one point turned about an axis."""

    centre_um: np.ndarray  # (3,)
    normal: np.ndarray  # (3,) unit, oriented so the turn is counter-clockwise about it
    radius_um: float
    rms_um: float  # RMS distance of the positions from the circle


@dataclass(frozen=True)
class StageAxisFit:
    """The rotary stage's axis: where it meets the sample plane, and its direction."""

    point_um: np.ndarray  # (3,) on the sample plane
    direction: np.ndarray  # (3,) unit, counter-clockwise positive seen from its tip
    circles: tuple[Circle3D, ...]  # one per target point used
    rms_um: float  # RMS distance of all positions from their circles


def fit_circle_3d(points_um: np.ndarray, angles_rad: np.ndarray) -> Circle3D:
    """Fit a circle to the positions of one point at known turn angles.

    The plane is the least-squares plane of the positions; the circle in it is the algebraic
    (Kasa) fit. The normal is flipped so that increasing angles turn counter-clockwise about it.

    Parameters
    ----------
    points_um : (A, 3) positions of the point, A >= 3, in angle order.
    angles_rad : (A,) the turn angle of each position.
    """
    X = np.asarray(points_um, dtype=np.float64)
    angles = np.asarray(angles_rad, dtype=np.float64)
    mean = X.mean(axis=0)
    _, _, vt = np.linalg.svd(X - mean)
    e1, e2, normal = vt
    uv = np.c_[(X - mean) @ e1, (X - mean) @ e2]
    A = np.c_[2 * uv, np.ones(len(uv))]
    (cu, cv, c), *_ = np.linalg.lstsq(A, np.sum(uv**2, axis=1), rcond=None)
    radius = float(np.sqrt(c + cu**2 + cv**2))
    centre = mean + cu * e1 + cv * e2
    r = X - centre
    # The turn from each position to the next must agree in sign with the angle step.
    turns = np.einsum("ij,j->i", np.cross(r[:-1], r[1:]), normal) * np.sign(np.diff(angles))
    if turns.sum() < 0:
        normal = -normal
    radial = np.linalg.norm(r - np.outer(r @ normal, normal), axis=1)
    off = np.sqrt((radial - radius) ** 2 + (r @ normal) ** 2)
    return Circle3D(
        centre_um=centre,
        normal=normal,
        radius_um=radius,
        rms_um=float(np.sqrt(np.mean(off**2))),
    )


def fit_stage_axis(
    points_um: np.ndarray, angles_rad: np.ndarray, *, min_radius_um: float = 200.0
) -> StageAxisFit:
    """Fit the rotary axis from target points triangulated (Eq. 4) at several stage angles.

    Each point's positions give a circle; the target lies on the sample plane, so every
    circle lies in it and all centres are (noisy copies of) the point where the axis meets
    it. The direction is the radius²-weighted mean of the circle normals and the point the
    same mean of the centres, moved along the axis onto the plane of the points.

    A point not seen at some angles (NaN there: dust over a dot, a dot left out of its grid)
    keeps its circle from the angles it was seen at, when there are at least
    `MIN_CIRCLE_ANGLES` of them spanning 20 degrees or more; else it is left out. Dropping it
    from every angle instead would leave few points once each image has lost a few.

    Parameters
    ----------
    points_um : (A, K, 3) the K target points at each of A angles; NaN where not seen.
    angles_rad : (A,) stage angles, counter-clockwise positive seen from above.
    min_radius_um : points closer to the axis than this are left out (their circle is noise).
    """
    X = np.asarray(points_um, dtype=np.float64)
    angles = np.asarray(angles_rad, dtype=np.float64)
    if X.ndim != 3 or X.shape[2] != 3 or X.shape[0] != len(angles):
        raise ValueError(f"expected (A, K, 3) points for {len(angles)} angles, got {X.shape}")
    if len(angles) < 3 or np.ptp(angles) < np.deg2rad(20):
        raise InputError(None, "the stage axis needs at least 3 angles spanning >= 20 degrees")
    circles = []
    for k in range(X.shape[1]):
        seen = np.all(np.isfinite(X[:, k]), axis=1)
        if seen.sum() >= MIN_CIRCLE_ANGLES and np.ptp(angles[seen]) >= np.deg2rad(20):
            circles.append(fit_circle_3d(X[seen, k], angles[seen]))
    circles = [c for c in circles if c.radius_um >= min_radius_um]
    if len(circles) < 2:
        raise InputError(None, f"fewer than 2 target points lie {min_radius_um} µm off the axis")
    w = np.array([c.radius_um**2 for c in circles])
    direction = np.sum([wi * c.normal for wi, c in zip(w, circles, strict=True)], axis=0)
    direction /= np.linalg.norm(direction)
    centre = np.sum([wi * c.centre_um for wi, c in zip(w, circles, strict=True)], axis=0) / w.sum()
    flat = X.reshape(-1, 3)
    plane_point = flat[np.all(np.isfinite(flat), axis=1)].mean(axis=0)
    point = centre + ((plane_point - centre) @ direction) * direction
    rms = float(np.sqrt(np.mean([c.rms_um**2 for c in circles])))
    return StageAxisFit(point_um=point, direction=direction, circles=tuple(circles), rms_um=rms)


def measure_t_c(
    m1_px: np.ndarray, m2_px: np.ndarray, field_px: np.ndarray | None = None
) -> np.ndarray:
    """Measure t_c, the C1 -> C2 translation of sample-plane points (Section III.B).

    The translation changes a little across the field (the views differ by more than a
    shift), so ``m1 - m2`` is fitted as a quadratic function of ``m1`` (affine below six
    points) and averaged over ``field_px``, the C1 pixels of the field t_c stands for; without
    them it is evaluated at the centroid of the points.

    Parameters
    ----------
    m1_px, m2_px : (K, 2) the same sample-plane points seen in C1 and C2, K >= 3.
    field_px : (M, 2) C1 pixels to average the translation over.

    Returns
    -------
    (2,) t_c such that a point seen at m in C1 is seen near m - t_c in C2.
    """
    m1 = np.asarray(m1_px, dtype=np.float64)
    m2 = np.asarray(m2_px, dtype=np.float64)
    if len(m1) < 3:
        raise InputError(None, f"t_c needs at least 3 target points in both views, got {len(m1)}")
    centre = m1.mean(axis=0)
    scale = float(np.sqrt(np.mean(np.sum((m1 - centre) ** 2, axis=1)))) or 1.0
    quadratic = len(m1) >= 6
    coef = np.linalg.lstsq(_terms(m1, centre, scale, quadratic), m1 - m2, rcond=None)[0]
    at = centre[None] if field_px is None else np.asarray(field_px, dtype=np.float64)
    return (_terms(at, centre, scale, quadratic) @ coef).mean(axis=0)


def _terms(m: np.ndarray, centre: np.ndarray, scale: float, quadratic: bool) -> np.ndarray:
    u, v = ((m - centre) / scale).T
    if not quadratic:
        return np.c_[np.ones_like(u), u, v]
    return np.c_[np.ones_like(u), u, v, u * u, u * v, v * v]
