"""Camera matrices from 3D-2D correspondences: normalised DLT, then reprojection refinement."""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from recon.camera import project
from recon.errors import InputError

log = logging.getLogger("fiberbond.calibration.dlt")

MIN_POINTS = 6
RECOMMENDED_POINTS = 28
#: Smallest spread of the points out of their best plane, relative to their largest spread.
PLANARITY_LIMIT = 1e-3


class DegenerateError(InputError):
    """Correspondences that cannot determine a camera matrix (too few, coplanar, collinear)."""


@dataclass(frozen=True)
class CameraFit:
    """A camera matrix solved from correspondences, with its reprojection errors."""

    P: np.ndarray  # (3, 4), scaled to unit Frobenius norm
    residuals_px: np.ndarray  # (N,) reprojection error of each correspondence
    rms_px: float
    max_px: float

    @property
    def n_points(self) -> int:
        """Number of correspondences used."""
        return len(self.residuals_px)


def solve_dlt(points_um: np.ndarray, pixels_px: np.ndarray) -> np.ndarray:
    """Solve a camera matrix by the normalised direct linear transform (Eq. 1).

    Points and pixels are first moved to their centroids and scaled to RMS distances sqrt(3)
    and sqrt(2) (Hartley normalisation), which makes the linear system well conditioned.

    Parameters
    ----------
    points_um : (N, 3) points in µm, N >= 6, not coplanar.
    pixels_px : (N, 2) their pixels.

    Returns
    -------
    (3, 4) camera matrix, unit Frobenius norm.

    Raises
    ------
    DegenerateError
        Fewer than six correspondences, or points that are coplanar or collinear.
    """
    X, x = _check(points_um, pixels_px)
    T3, Xn = _normaliser(X)
    T2, xn = _normaliser(x)
    n = len(X)
    Xh = np.c_[Xn, np.ones(n)]
    A = np.zeros((2 * n, 12))
    A[0::2, 0:4] = Xh
    A[0::2, 8:12] = -xn[:, 0:1] * Xh
    A[1::2, 4:8] = Xh
    A[1::2, 8:12] = -xn[:, 1:2] * Xh
    _, _, vt = np.linalg.svd(A)
    P = np.linalg.inv(T2) @ vt[-1].reshape(3, 4) @ T3
    return _unit(P)


def refine_camera_matrix(
    P0: np.ndarray,
    points_um: np.ndarray,
    pixels_px: np.ndarray,
    *,
    sigma_px: np.ndarray | None = None,
) -> np.ndarray:
    """Minimise the reprojection error of ``P0`` over the correspondences (Levenberg-Marquardt).

    The matrix is optimised in the normalised coordinates of the DLT with its largest entry
    held fixed, so the scale ambiguity of P leaves no free direction. With ``sigma_px`` (N,),
    each pixel's standard error, every residual is divided by it (maximum likelihood for
    Gaussian pixel errors); without it all weigh the same.

    Returns
    -------
    (3, 4) refined camera matrix, unit Frobenius norm.
    """
    X, x = _check(points_um, pixels_px)
    T3, Xn = _normaliser(X)
    T2, xn = _normaliser(x)
    Pn = T2 @ P0 @ np.linalg.inv(T3)
    Pn = Pn / Pn.flat[np.argmax(np.abs(Pn))]
    fixed = int(np.argmax(np.abs(Pn)))
    free = np.delete(np.arange(12), fixed)

    def matrix(p: np.ndarray) -> np.ndarray:
        flat = np.ones(12)
        flat[free] = p
        return flat.reshape(3, 4)

    weight = np.ones(len(X)) if sigma_px is None else 1.0 / _check_sigma(sigma_px, len(X))

    def residuals(p: np.ndarray) -> np.ndarray:
        return ((project(matrix(p), Xn) - xn) * weight[:, None]).ravel()

    result = least_squares(residuals, Pn.flat[free], method="lm", xtol=1e-12, ftol=1e-12)
    return _unit(np.linalg.inv(T2) @ matrix(result.x) @ T3)


def fit_camera_matrix(
    points_um: np.ndarray, pixels_px: np.ndarray, *, sigma_px: np.ndarray | None = None
) -> CameraFit:
    """Solve by normalised DLT, refine by LM, and report the reprojection errors.

    ``sigma_px`` (N,), the pixels' standard errors, weighs the refinement
    (`refine_camera_matrix`); the reported errors are unweighted. Logs a warning below the 28
    correspondences the seed paper recommends (Section II.C).
    """
    X, x = _check(points_um, pixels_px)
    if len(X) < RECOMMENDED_POINTS:
        log.warning("only %d correspondences; %d are recommended", len(X), RECOMMENDED_POINTS)
    P = refine_camera_matrix(solve_dlt(X, x), X, x, sigma_px=sigma_px)
    err = np.linalg.norm(project(P, X) - x, axis=1)
    return CameraFit(
        P=P,
        residuals_px=err,
        rms_px=float(np.sqrt(np.mean(err**2))),
        max_px=float(err.max()),
    )


def _check(points_um: np.ndarray, pixels_px: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    X = np.asarray(points_um, dtype=np.float64)
    x = np.asarray(pixels_px, dtype=np.float64)
    if X.ndim != 2 or X.shape[1] != 3 or x.shape != (len(X), 2):
        raise ValueError(f"expected (N, 3) points and (N, 2) pixels, got {X.shape}, {x.shape}")
    if len(X) < MIN_POINTS:
        raise DegenerateError(
            None, f"{len(X)} correspondences; a camera matrix needs at least {MIN_POINTS}"
        )
    spread = np.linalg.svd(X - X.mean(axis=0), compute_uv=False)
    if spread[2] < PLANARITY_LIMIT * spread[0]:
        raise DegenerateError(
            None,
            "the 3D points are coplanar or collinear (out-of-plane spread "
            f"{spread[2] / np.sqrt(len(X)):.3g} µm RMS); move the manipulator in all three "
            "axes",
        )
    return X, x


def _check_sigma(sigma_px: np.ndarray, n: int) -> np.ndarray:
    s = np.asarray(sigma_px, dtype=np.float64)
    if s.shape != (n,) or not np.all(np.isfinite(s) & (s > 0)):
        raise ValueError(f"expected ({n},) positive finite pixel standard errors, got {s}")
    return s


def _normaliser(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Similarity T taking the points to centroid 0 and RMS distance sqrt(dim); (T, T(points))."""
    dim = points.shape[1]
    centre = points.mean(axis=0)
    rms = np.sqrt(np.mean(np.sum((points - centre) ** 2, axis=1)))
    s = np.sqrt(dim) / rms
    T = np.eye(dim + 1)
    T[:dim, :dim] *= s
    T[:dim, dim] = -s * centre
    return T, (points - centre) * s


def _unit(P: np.ndarray) -> np.ndarray:
    P = P / np.linalg.norm(P)
    # Fix the sign so points in front of the camera have positive w.
    return P if np.linalg.det(P[:, :3]) >= 0 else -P
