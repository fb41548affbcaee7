"""Ordered polylines (fibre centrelines, skeleton paths): arc length, resampling, smoothing."""

from __future__ import annotations

import numpy as np
from scipy.spatial import KDTree


def arc_length_um(polyline_um: np.ndarray) -> np.ndarray:
    """Return the cumulative arc length at each vertex of an (N, D) polyline, (N,), from 0."""
    steps = np.linalg.norm(np.diff(polyline_um, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(steps)])


def resample(polyline_um: np.ndarray, spacing_um: float) -> np.ndarray:
    """Resample a polyline at equal arc-length steps of at most ``spacing_um``, ends kept.

    Parameters
    ----------
    polyline_um : (N, D) vertices, N >= 2.
    spacing_um : largest distance along the polyline between consecutive output vertices.

    Returns
    -------
    (K, D) vertices on the input polyline, the first and last equal to the input's.
    """
    points = np.asarray(polyline_um, dtype=np.float64)
    s = arc_length_um(points)
    count = max(int(np.ceil(s[-1] / spacing_um)), 1) + 1
    targets = np.linspace(0.0, s[-1], count)
    return np.stack([np.interp(targets, s, column) for column in points.T], axis=1)


def point_at(polyline: np.ndarray, index: np.ndarray) -> np.ndarray:
    """Points (M, D) at fractional vertex indices (M,) of a polyline (N, D), linearly."""
    i = np.clip(np.floor(index).astype(np.int64), 0, len(polyline) - 2)
    t = (index - i)[:, None]
    return polyline[i] * (1 - t) + polyline[i + 1] * t


def smooth_resample(points_px: np.ndarray, sigma_px: float, step_px: float = 1.0) -> np.ndarray:
    """Smooth an ordered polyline along its length and resample it every ``step_px`` of arc.

    A Gaussian-weighted local linear fit (not a plain average) so the ends do not shrink.

    Returns
    -------
    (K, D) points, the first and last at the polyline's ends.
    """
    s = arc_length_um(points_px)
    n = max(int(np.ceil(s[-1] / step_px)), 1) + 1
    s_out = np.linspace(0.0, s[-1], n)
    if sigma_px <= 0:
        return np.stack([np.interp(s_out, s, c) for c in points_px.T], axis=1)
    return local_linear(s, points_px, s_out, sigma_px)


def local_linear(
    s_in: np.ndarray,
    values: np.ndarray,
    s_out: np.ndarray,
    sigma: float,
    *,
    weights: np.ndarray | None = None,
) -> np.ndarray:
    """Gaussian-weighted local linear regression of ``values`` (N, D) over sorted ``s_in``.

    Only inputs within 4 sigma of each output count, so the cost is linear in the length.
    ``weights`` (N,) multiply the Gaussian (inverse variances of the values).
    """
    fit, _ = local_linear_support(s_in, values, s_out, sigma, weights=weights)
    return fit


def local_linear_support(
    s_in: np.ndarray,
    values: np.ndarray,
    s_out: np.ndarray,
    sigma: float,
    *,
    weights: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The fit of `local_linear` (n_out, D) and the summed weight behind each output, (n_out,)."""
    lo = np.searchsorted(s_in, s_out - 4 * sigma)
    hi = np.searchsorted(s_in, s_out + 4 * sigma, side="right")
    width = max(int(np.max(hi - lo)), 1) if s_out.size else 1
    idx = lo[:, None] + np.arange(width)[None, :]
    valid = idx < hi[:, None]
    idx = np.minimum(idx, s_in.size - 1)
    ds = s_in[idx] - s_out[:, None]
    w = np.exp(-0.5 * (ds / sigma) ** 2) * valid
    if weights is not None:
        w = w * weights[idx]
    s0 = w.sum(1)
    s1 = (w * ds).sum(1)
    s2 = (w * ds * ds).sum(1)
    v = values[idx]  # (n_out, width, D)
    t0 = np.einsum("ow,owd->od", w, v)
    t1 = np.einsum("ow,owd->od", w * ds, v)
    det = s0 * s2 - s1 * s1
    # Where the window holds points on one side only the slope is ill-posed: use the mean.
    ok = det > 1e-6 * np.maximum(s0 * s2, 1e-300)
    safe = np.where(ok, det, 1.0)
    fit = (s2[:, None] * t0 - s1[:, None] * t1) / safe[:, None]
    mean = t0 / np.maximum(s0, 1e-300)[:, None]
    return np.where(ok[:, None], fit, mean), s0


def closest_approach(a_um: np.ndarray, b_um: np.ndarray) -> tuple[np.ndarray, float]:
    """Midpoint and distance of the closest approach of polylines ``a`` (N, 3) and ``b`` (M, 3).

    The nearest pair of vertices is refined on the segments around it (exact for polylines
    whose vertices are closer together than their distance of approach varies). This is the
    bond point: where two fibres touch, the contact lies midway between their centrelines.
    """
    a = np.asarray(a_um, dtype=np.float64)
    b = np.asarray(b_um, dtype=np.float64)
    d, nearest = KDTree(b).query(a)
    i = int(np.argmin(d))
    j = int(np.asarray(nearest)[i])
    best = (float(np.min(d)), a[i], b[j])
    for ia in (i - 1, i):
        for jb in (j - 1, j):
            if 0 <= ia < len(a) - 1 and 0 <= jb < len(b) - 1:
                p, q = _segment_closest(a[ia], a[ia + 1], b[jb], b[jb + 1])
                dist = float(np.linalg.norm(p - q))
                if dist < best[0]:
                    best = (dist, p, q)
    return (best[1] + best[2]) / 2, best[0]


def _segment_closest(
    p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Closest points of segments p0-p1 and q0-q1 (clamped least squares)."""
    u, v, w = p1 - p0, q1 - q0, p0 - q0
    a, b, c, d, e = u @ u, u @ v, v @ v, u @ w, v @ w
    den = a * c - b * b
    s = np.clip((b * e - c * d) / den, 0.0, 1.0) if den > 1e-12 else 0.0
    t = np.clip((b * s + e) / c, 0.0, 1.0) if c > 1e-12 else 0.0
    s = np.clip((b * t - d) / a, 0.0, 1.0) if a > 1e-12 else 0.0
    return p0 + s * u, q0 + t * v
