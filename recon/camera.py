"""Camera matrices: projection (Eq. 1) and triangulation of pixel pairs (Eq. 4)."""

from __future__ import annotations

import numpy as np


def project(P: np.ndarray, points_um: np.ndarray) -> np.ndarray:
    """Project 3D points through a camera matrix, Eq. (1).

    Parameters
    ----------
    P : (3, 4) camera matrix of the points' frame.
    points_um : (N, 3) points in µm.

    Returns
    -------
    (N, 2) pixels ``[u, v]``.
    """
    points_um = np.asarray(points_um, dtype=np.float64).reshape(-1, 3)
    m = points_um @ P[:, :3].T + P[:, 3]
    return m[:, :2] / m[:, 2:3]


def rays_at_height(P: np.ndarray, m_px: np.ndarray, z_um: np.ndarray) -> np.ndarray:
    """Points (N, 3) where the rays of pixels ``m_px`` (N, 2) through ``P`` reach ``z_um`` (N,)."""
    r1 = m_px[:, :1] * P[2] - P[0]  # (N, 4): r . [X, Y, Z, 1] = 0
    r2 = m_px[:, 1:2] * P[2] - P[1]
    A = np.stack([r1[:, :2], r2[:, :2]], axis=1)  # (N, 2, 2) in X, Y
    b = -np.stack([r1[:, 2] * z_um + r1[:, 3], r2[:, 2] * z_um + r2[:, 3]], axis=1)
    xy = np.linalg.solve(A, b[:, :, None])[:, :, 0]
    return np.c_[xy, z_um]


def triangulate(P1: np.ndarray, P2: np.ndarray, m1_px: np.ndarray, m2_px: np.ndarray) -> np.ndarray:
    """Solve the equation pair of Eq. (4) for every pixel pair by linear least squares.

    Each point solves the four DLT equations of both views in the least-squares sense for its
    three coordinates; rows are normalised so that each view weighs by pixel error.

    Parameters
    ----------
    P1, P2 : (3, 4) camera matrices of C1 and C2 in one frame.
    m1_px, m2_px : (N, 2) corresponding pixels in C1 and C2.

    Returns
    -------
    (N, 3) points in µm in the frame of the camera matrices.
    """
    m1 = np.asarray(m1_px, dtype=np.float64).reshape(-1, 2)
    m2 = np.asarray(m2_px, dtype=np.float64).reshape(-1, 2)
    if m1.shape != m2.shape:
        raise ValueError(f"pixel arrays differ in shape: {m1.shape} vs {m2.shape}")
    # Conditioning: the matrices hold µm and pixels of very different magnitudes, so each row
    # is normalised by the norm of its 3D part and the unknown is taken relative to a nearby
    # point (the least-squares point of the mean pixels).
    rows = []
    for P, m in ((P1, m1), (P2, m2)):
        rows.append(m[:, 0:1] * P[2] - P[0])
        rows.append(m[:, 1:2] * P[2] - P[1])
    A = np.stack(rows, axis=1)  # (N, 4, 4)
    scale = np.linalg.norm(A[:, :, :3], axis=2, keepdims=True)
    A = A / np.where(scale > 0, scale, 1.0)
    centre = _centre_hint(P1, P2, m1, m2)
    T = np.eye(4)
    T[:3, 3] = centre
    A = A @ T
    # Inhomogeneous least squares: the homogeneous SVD solution weighs the scale coordinate
    # against µm, so with noisy pixels and a point near the hint it can fly off to infinity.
    M, b = A[:, :, :3], -A[:, :, 3]
    MtM = np.einsum("nki,nkj->nij", M, M)
    Mtb = np.einsum("nki,nk->ni", M, b)
    return np.linalg.solve(MtM, Mtb[..., None])[..., 0] + centre


def pixel_size_um(P: np.ndarray, point_um: np.ndarray, normal: np.ndarray | None = None) -> float:
    """Return the µm per pixel of camera P on the plane through ``point_um`` (default: z plane).

    The scale is the square root of the area of the pixel's footprint on the plane.
    """
    point = np.asarray(point_um, dtype=np.float64)
    n = np.array([0.0, 0.0, 1.0]) if normal is None else np.asarray(normal, float)
    n = n / np.linalg.norm(n)
    e1 = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    step_um = 10.0
    m = project(P, np.stack([point, point + step_um * e1, point + step_um * e2]))
    J = np.stack([m[1] - m[0], m[2] - m[0]], axis=1) / step_um  # px per µm
    return float(1.0 / np.sqrt(abs(np.linalg.det(J))))


def _centre_hint(P1: np.ndarray, P2: np.ndarray, m1: np.ndarray, m2: np.ndarray) -> np.ndarray:
    """A rough 3D location of the points, for conditioning: the least-squares point of the mean."""
    rows = []
    for P, m in ((P1, m1.mean(axis=0)), (P2, m2.mean(axis=0))):
        rows.append(m[0] * P[2] - P[0])
        rows.append(m[1] * P[2] - P[1])
    A = np.array(rows)
    return np.linalg.lstsq(A[:, :3], -A[:, 3], rcond=None)[0]
