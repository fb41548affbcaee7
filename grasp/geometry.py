"""Geometry of the grasp search: grasp-section directions and nearest-vertex distances.

The polyline basics (points at arc lengths, distances to segments) are in recon.polyline.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import KDTree

from recon.polyline import point_at_arc_length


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


def nearest_distance_um(query_um: np.ndarray, vertices_um: np.ndarray) -> np.ndarray:
    """Distance from each query point to the nearest vertex, by a KD-tree, (N,) µm.

    SciPy's KD-tree rather than Open3D's: the answers are the same (a test holds them to each
    other), but importing Open3D costs every detection worker about 200 MB of memory for this
    one query (docs/benchmarks.md, issue 14). Open3D stays at the edges: LineSet export and
    the cross-check's fibre distances.
    """
    return np.asarray(KDTree(np.asarray(vertices_um)).query(np.asarray(query_um))[0], float)
