"""Geometry of the grasp search: grasp-section directions and nearest-vertex distances.

The polyline basics (points at arc lengths, distances to segments) are in recon.polyline.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import KDTree

from recon.polyline import point_at_arc_length, polyline_distance_um, resample


def chord_angle_rad(
    polyline_um: np.ndarray, s_um: np.ndarray, at_um: np.ndarray, length_um: float
) -> np.ndarray:
    """Return the xy direction of each grasp section, Condition 5, as an angle in [0, π).

    The grasp section of the point at arc length ``at`` runs from ``at - length/2`` to
    ``at + length/2``, cut short at the fibre's ends; its direction is the chord between those
    two points projected on the xy plane. A section with no xy extent gets NaN, which fails
    every angle test.

    Returns
    -------
    (K,) angle of the undirected chord line, radians.
    """
    at = np.asarray(at_um, dtype=np.float64)
    before = point_at_arc_length(polyline_um, s_um, at - length_um / 2)
    after = point_at_arc_length(polyline_um, s_um, at + length_um / 2)
    d = after[:, :2] - before[:, :2]
    angle = np.mod(np.arctan2(d[:, 1], d[:, 0]), np.pi)
    return np.where(np.hypot(d[:, 0], d[:, 1]) > 1e-9, angle, np.nan)


def line_angle_between_rad(a_rad: np.ndarray, b_rad: np.ndarray) -> np.ndarray:
    """Return the acute angle between undirected lines at angles a and b, in [0, π/2]."""
    d = np.mod(np.asarray(a_rad) - np.asarray(b_rad), np.pi)
    return np.minimum(d, np.pi - d)


def nearest_distance_um(
    query_um: np.ndarray, vertices_um: np.ndarray | KDTree, *, upper_um: float = np.inf
) -> np.ndarray:
    """Distance from each query point to the nearest vertex, by a KD-tree, (N,) µm.

    ``vertices_um`` are the (M, 3) vertices, or a KD-tree already built over them (to query one
    set of vertices more than once). Query points with no vertex within ``upper_um`` get inf
    (the search stops early there).

    SciPy's KD-tree rather than Open3D's: the answers are the same (a test holds them to each
    other), but importing Open3D costs every detection worker about 200 MB of memory for this
    one query (docs/benchmarks.md, issue 14). Open3D stays at the edges: LineSet export and
    the cross-check's fibre distances.
    """
    tree = vertices_um if isinstance(vertices_um, KDTree) else KDTree(np.asarray(vertices_um))
    return np.asarray(tree.query(np.asarray(query_um), distance_upper_bound=upper_um)[0], float)


_SCREEN_STRIDE = 16  # every how many points `clear_of_polyline` queries first


def clear_of_polyline(
    points_um: np.ndarray, polyline_um: np.ndarray, min_um: np.ndarray, *, spacing_um: float
) -> np.ndarray:
    """Whether each point lies at least ``min_um`` (its own, (N,)) from the polyline, (N,) bool.

    ``points_um`` (N, 3) are consecutive points at most ``spacing_um`` apart (a resampled
    fibre). The answer is that of the exact distance to the polyline's segments (Condition 3),
    found cheaply: the distance to the polyline resampled at ``spacing_um`` exceeds the exact
    one by at most half the spacing, and the distance is 1-Lipschitz, so querying every 16th
    point settles every point whose screened neighbour is clear of ``min_um`` by more than
    their separation; the rest are queried, and the few within half a spacing of ``min_um``
    measured exactly on the segments.
    """
    points = np.asarray(points_um, dtype=np.float64)
    need = np.broadcast_to(np.asarray(min_um, dtype=np.float64), (len(points),))
    tree = KDTree(resample(polyline_um, spacing_um))  # built once, queried twice
    slack = spacing_um / 2
    n = len(points)
    if n == 0:
        return np.zeros(0, bool)
    screened = np.unique(np.r_[np.arange(0, n, _SCREEN_STRIDE), n - 1])
    slot = np.searchsorted(screened, np.arange(n))  # the first screened point at or after each
    after, before = screened[slot], screened[np.maximum(slot - 1, 0)]
    to_after = np.linalg.norm(points - points[after], axis=1)
    to_before = np.linalg.norm(points - points[before], axis=1)
    screen = np.where(to_before < to_after, before, after)  # each point's screening neighbour
    apart = np.minimum(to_before, to_after)
    upper = float(need.max() + slack + apart.max())  # beyond it every point is clear
    at_screen = np.full(n, np.nan)
    at_screen[screened] = nearest_distance_um(points[screened], tree, upper_um=upper)
    vertex = at_screen[screen]
    clear = vertex - slack - apart >= need
    undecided = np.flatnonzero(~clear & (vertex + apart >= need))
    fine = nearest_distance_um(points[undecided], tree)
    clear[undecided] = fine >= need[undecided] + slack
    close = undecided[(fine >= need[undecided]) & (fine < need[undecided] + slack)]
    clear[close] = polyline_distance_um(points[close], polyline_um) >= need[close]
    return clear
