"""Ordered polylines (fibre centrelines, skeleton paths): arc length, points along them,
even resampling, smoothing, distances, and the naming of reconstructed fibres after true ones.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import KDTree

from recon._local_fit import local_linear_fit, local_quadratic_fit


def arc_length_um(polyline_um: np.ndarray) -> np.ndarray:
    """Return the cumulative arc length at each vertex of an (N, D) polyline, (N,), from 0."""
    steps = np.linalg.norm(np.diff(polyline_um, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(steps)])


def point_at_arc_length(polyline_um: np.ndarray, s_um: np.ndarray, at_um: np.ndarray) -> np.ndarray:
    """Return the points at arc lengths ``at_um`` (clipped to the ends), (K, D).

    ``s_um`` is the polyline's `arc_length_um`.
    """
    at = np.clip(at_um, 0.0, s_um[-1])
    return np.stack([np.interp(at, s_um, column) for column in np.asarray(polyline_um).T], axis=1)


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
    return point_at_arc_length(points, s, _even_steps(s[-1], spacing_um))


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
    s_out = _even_steps(s[-1], step_px)
    if sigma_px <= 0:
        return point_at_arc_length(points_px, s, s_out)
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


def window_indices(
    s_in: np.ndarray, s_out: np.ndarray, half_width: float
) -> tuple[np.ndarray, np.ndarray]:
    """Indices into sorted ``s_in`` of each output's window ``s_out ± half_width``.

    Returns ``idx`` (n_out, width), padded with the last index, and ``valid`` (n_out, width),
    False on the padding.
    """
    lo = np.searchsorted(s_in, s_out - half_width)
    hi = np.searchsorted(s_in, s_out + half_width, side="right")
    width = max(int(np.max(hi - lo)), 1) if s_out.size else 1
    idx = lo[:, None] + np.arange(width)[None, :]
    valid = idx < hi[:, None]
    return np.minimum(idx, s_in.size - 1), valid


def local_linear_support(
    s_in: np.ndarray,
    values: np.ndarray,
    s_out: np.ndarray,
    sigma: float,
    *,
    weights: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The fit of `local_linear` (n_out, D) and the summed weight behind each output, (n_out,).

    Compiled (`recon._local_fit`); `local_linear_support_reference` is the same sums in numpy.
    """
    s_in = np.ascontiguousarray(s_in, dtype=np.float64)
    s_out = np.ascontiguousarray(s_out, dtype=np.float64)
    lo = np.searchsorted(s_in, s_out - 4 * sigma)
    hi = np.searchsorted(s_in, s_out + 4 * sigma, side="right")
    w = np.ones(s_in.size) if weights is None else np.ascontiguousarray(weights, np.float64)
    v = np.ascontiguousarray(values, dtype=np.float64)
    return local_linear_fit(s_in, v, w, s_out, lo, hi, float(sigma))


def local_linear_support_reference(
    s_in: np.ndarray,
    values: np.ndarray,
    s_out: np.ndarray,
    sigma: float,
    *,
    weights: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """`local_linear_support` vectorised in numpy (the reference the compiled one is tested on)."""
    idx, valid = window_indices(s_in, s_out, 4 * sigma)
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


def local_quadratic_support(
    s_in: np.ndarray, values: np.ndarray, s_out: np.ndarray, sigma: float, weights: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Gaussian-weighted local quadratic fit of ``values`` (N, D) at ``s_out``, and its support.

    For bridging a gap without samples of its own: a local line there errs by about
    curvature x sigma^2 / 2 where a parabola follows the curvature of the two sides (a curling
    fibre across the overlap in 2D, `recon.centreline`; the top fibre's drape in height,
    `recon.correspond.epipolar`); where the window's points cannot fix a parabola, the local
    line (`local_linear_support`). ``support`` is the summed weight of the window.

    Compiled (`recon._local_fit`); `local_quadratic_support_reference` is the same fit in numpy.
    """
    s_in = np.ascontiguousarray(s_in, dtype=np.float64)
    s_out = np.ascontiguousarray(s_out, dtype=np.float64)
    lo = np.searchsorted(s_in, s_out - 4 * sigma)
    hi = np.searchsorted(s_in, s_out + 4 * sigma, side="right")
    w = np.ascontiguousarray(weights, np.float64)
    v = np.ascontiguousarray(values, dtype=np.float64)
    fit, support, ok = local_quadratic_fit(s_in, v, w, s_out, lo, hi, float(sigma))
    if not np.all(ok):
        fit[~ok], _ = local_linear_fit(s_in, v, w, s_out[~ok], lo[~ok], hi[~ok], float(sigma))
    return fit, support


def local_quadratic_support_reference(
    s_in: np.ndarray, values: np.ndarray, s_out: np.ndarray, sigma: float, weights: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """`local_quadratic_support` vectorised in numpy (the reference the compiled one is tested on).

    Here the conditioning test takes the determinant from `numpy.linalg.det`.
    """
    idx, valid = window_indices(s_in, s_out, 4 * sigma)
    ds = (s_in[idx] - s_out[:, None]) / sigma
    w = np.exp(-0.5 * ds**2) * valid * weights[idx]
    v = values[idx]  # (n_out, width, D)
    wd = w * ds
    wdd = wd * ds
    m = np.stack([w.sum(1), wd.sum(1), wdd.sum(1), (wdd * ds).sum(1), (wdd * ds * ds).sum(1)], 1)
    gram = m[:, [[0, 1, 2], [1, 2, 3], [2, 3, 4]]]  # (n_out, 3, 3) moments of the window
    rhs = np.stack([np.einsum("ow,owd->od", x, v) for x in (w, wd, wdd)], axis=1)
    support = m[:, 0]
    # The window's points fix a parabola when its moment matrix is well conditioned; the
    # determinant relative to the support cubed is scale-free (offsets are in sigmas).
    ok = np.linalg.det(gram) > 1e-6 * np.maximum(support, 1e-300) ** 3
    fit = np.zeros((len(s_out), values.shape[1]))
    if np.any(ok):
        fit[ok] = np.einsum("oi,oid->od", _first_row_of_inverse(gram[ok]), rhs[ok])
    if not np.all(ok):
        linear, _ = local_linear_support(s_in, values, s_out[~ok], sigma, weights=weights)
        fit[~ok] = linear
    return fit, support


def _first_row_of_inverse(m: np.ndarray) -> np.ndarray:
    """First row of the inverse of each symmetric 3x3 matrix (n, 3, 3), by cofactors, (n, 3).

    The fit's value at the window's centre is that row times the right-hand side; cofactors
    are one vectorised expression where a batched solve calls LAPACK once per matrix.
    """
    a, b, c = m[:, 0, 0], m[:, 0, 1], m[:, 0, 2]
    d, e, f = m[:, 1, 1], m[:, 1, 2], m[:, 2, 2]
    c00 = d * f - e * e
    c01 = c * e - b * f
    c02 = b * e - c * d
    det = a * c00 + b * c01 + c * c02
    return np.stack([c00, c01, c02], axis=1) / det[:, None]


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


def polyline_distance_um(points_um: np.ndarray, polyline_um: np.ndarray) -> np.ndarray:
    """Exact distance from each point to an (M, 3) polyline (its segments), (N,) µm."""
    return _nearest_on_segments(points_um, polyline_um)[0]


def project_arc_length_um(points_um: np.ndarray, polyline_um: np.ndarray) -> np.ndarray:
    """Return the arc length of the nearest point on the polyline to each point, (N,) µm."""
    _, segment, t = _nearest_on_segments(points_um, polyline_um)
    s = arc_length_um(polyline_um)
    return s[segment] + t * (s[segment + 1] - s[segment])


_SAMPLE_UM = 0.5  # sampling of the curves whose distances the evaluation reports
_BOUND_STRIDE = 10  # every how many samples the naming's lower bound queries exactly


def symmetric_mean_distance_um(a_um: np.ndarray, b_um: np.ndarray) -> float:
    """Mean of the two one-sided mean distances between polylines (sampled every 0.5 µm)."""
    a, b = resample(a_um, _SAMPLE_UM), resample(b_um, _SAMPLE_UM)
    return _symmetric_mean(a, KDTree(a), b, KDTree(b))


def _symmetric_mean(a: np.ndarray, tree_a: KDTree, b: np.ndarray, tree_b: KDTree) -> float:
    ab = np.asarray(tree_b.query(a)[0])
    ba = np.asarray(tree_a.query(b)[0])
    return 0.5 * (float(ab.mean()) + float(ba.mean()))


def _one_sided_mean_lower_bound(a: np.ndarray, tree_b: KDTree) -> float:
    """A lower bound of the mean distance from the samples ``a`` to the tree's points.

    Only every `_BOUND_STRIDE`-th sample is queried. The distance to a fixed set changes by no
    more than the step between neighbouring samples (at most 0.5 µm apart along a resampled
    polyline), so a sample k steps from a queried one is at least that one's distance minus
    k * 0.5 µm. Far curves are the KD-tree's slow case; this makes them cheap.
    """
    queried = np.arange(0, len(a), _BOUND_STRIDE)
    d = np.asarray(tree_b.query(a[queried])[0])
    nearest = np.minimum(np.rint(np.arange(len(a)) / _BOUND_STRIDE).astype(int), len(queried) - 1)
    steps = np.abs(np.arange(len(a)) - queried[nearest])
    return float(np.mean(d[nearest] - steps * _SAMPLE_UM))


@dataclass(frozen=True)
class FiberMatch:
    """Which true fibre each reconstructed one is, and how far apart the two are."""

    names: dict[str, str]  # reconstructed name -> true name
    distance_um: dict[str, float]  # reconstructed name -> symmetric mean distance to its match


def match_to_truth(reconstructed: dict[str, np.ndarray], true: dict[str, np.ndarray]) -> FiberMatch:
    """Name reconstructed fibres ``A`` and ``B`` after the true ones: the cheaper assignment.

    The cost of an assignment is the sum of `symmetric_mean_distance_um` of its two pairs,
    rather than a median of one-sided distances from a subsample of the reconstruction's
    vertices: that median names a fibre by half of its vertices and ignores every part of the
    true fibre that was not reconstructed, while the symmetric mean counts both curves whole.
    It is also the fibre error the evaluation reports, so a bond is scored, and its grasp
    checked, under the one naming that minimises that error (two rules could disagree on a
    poor reconstruction, scoring it under one naming and checking its grasp under the other).
    The crossed assignment is computed exactly only when a lower bound of its cost does not
    already exceed the straight one's, so the answer is always that of the exact rule.

    Parameters
    ----------
    reconstructed, true : ``A`` and ``B`` as (N, 3) polylines in one frame.
    """
    curves = {
        (side, name): resample(lines[name], _SAMPLE_UM)
        for side, lines in (("r", reconstructed), ("t", true))
        for name in "AB"
    }
    trees = {key: KDTree(curve) for key, curve in curves.items()}

    def exact(r: str, t: str) -> float:
        return _symmetric_mean(curves["r", r], trees["r", r], curves["t", t], trees["t", t])

    def bound(r: str, t: str) -> float:
        return 0.5 * (
            _one_sided_mean_lower_bound(curves["r", r], trees["t", t])
            + _one_sided_mean_lower_bound(curves["t", t], trees["r", r])
        )

    d = {("A", "A"): exact("A", "A"), ("B", "B"): exact("B", "B")}
    straight = d["A", "A"] + d["B", "B"]
    names = {"A": "A", "B": "B"}
    if bound("A", "B") + bound("B", "A") < straight:
        d["A", "B"], d["B", "A"] = exact("A", "B"), exact("B", "A")
        if d["A", "B"] + d["B", "A"] < straight:
            names = {"A": "B", "B": "A"}
    return FiberMatch(names=names, distance_um={r: d[r, t] for r, t in names.items()})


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


def _even_steps(length: float, step: float) -> np.ndarray:
    """Arc lengths from 0 to ``length`` at equal steps of at most ``step``, ends included."""
    return np.linspace(0.0, length, max(int(np.ceil(length / step)), 1) + 1)


def _nearest_on_segments(
    points_um: np.ndarray, polyline_um: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For each point: distance to the polyline, the nearest segment, the position on it (0-1)."""
    points = np.asarray(points_um, dtype=np.float64).reshape(-1, 3)
    a = polyline_um[:-1]
    ab = polyline_um[1:] - a
    ab2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
    dist = np.empty(len(points))
    segment = np.empty(len(points), dtype=np.intp)
    position = np.empty(len(points))
    for i, p in enumerate(points):
        t = np.clip(np.einsum("ij,ij->i", p - a, ab) / ab2, 0.0, 1.0)
        d2 = np.sum((a + t[:, None] * ab - p) ** 2, axis=1)
        k = int(np.argmin(d2))
        dist[i], segment[i], position[i] = np.sqrt(d2[k]), k, t[k]
    return dist, segment, position
