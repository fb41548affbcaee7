"""Polyline geometry for the grasp search: points at arc lengths, chords, distances."""

from __future__ import annotations

import numpy as np

from recon.polyline import arc_length_um


def point_at(polyline_um: np.ndarray, s_um: np.ndarray, at_um: np.ndarray) -> np.ndarray:
    """Return the points at arc lengths ``at_um`` (clipped to the ends), (K, 3)."""
    at = np.clip(at_um, 0.0, s_um[-1])
    return np.stack([np.interp(at, s_um, polyline_um[:, c]) for c in range(3)], axis=1)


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
    before = point_at(polyline_um, s_um, at - length_um / 2)
    after = point_at(polyline_um, s_um, at + length_um / 2)
    d = after[:, :2] - before[:, :2]
    angle = np.mod(np.arctan2(d[:, 1], d[:, 0]), np.pi)
    return np.where(np.hypot(d[:, 0], d[:, 1]) > 1e-9, angle, np.nan)


def line_angle_between_rad(a_rad: np.ndarray, b_rad: np.ndarray) -> np.ndarray:
    """Return the acute angle between undirected lines at angles a and b, in [0, π/2]."""
    d = np.mod(np.asarray(a_rad) - np.asarray(b_rad), np.pi)
    return np.minimum(d, np.pi - d)


def nearest_distance_um(query_um: np.ndarray, vertices_um: np.ndarray) -> np.ndarray:
    """Distance from each query point to the nearest vertex, by Open3D's KD-tree, (N,) µm."""
    # Imported here: Open3D takes most of a second to load and only this query needs it.
    import open3d as o3d

    nns = o3d.core.nns.NearestNeighborSearch(
        o3d.core.Tensor.from_numpy(np.ascontiguousarray(vertices_um))
    )
    nns.knn_index()
    _, d2 = nns.knn_search(o3d.core.Tensor.from_numpy(np.ascontiguousarray(query_um)), 1)
    return np.sqrt(d2.numpy()[:, 0])


def polyline_distance_um(points_um: np.ndarray, polyline_um: np.ndarray) -> np.ndarray:
    """Exact distance from each point to an (M, 3) polyline (its segments), (N,) µm."""
    points = np.asarray(points_um, dtype=np.float64).reshape(-1, 3)
    a = polyline_um[:-1]
    ab = polyline_um[1:] - a
    ab2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
    out = np.empty(len(points))
    for i, p in enumerate(points):
        t = np.clip(np.einsum("ij,ij->i", p - a, ab) / ab2, 0.0, 1.0)
        out[i] = np.sqrt(np.min(np.sum((a + t[:, None] * ab - p) ** 2, axis=1)))
    return out


def project_arc_length_um(points_um: np.ndarray, polyline_um: np.ndarray) -> np.ndarray:
    """Return the arc length of the nearest point on the polyline to each point, (N,) µm."""
    points = np.asarray(points_um, dtype=np.float64).reshape(-1, 3)
    s = arc_length_um(polyline_um)
    a = polyline_um[:-1]
    ab = polyline_um[1:] - a
    ab2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
    out = np.empty(len(points))
    for i, p in enumerate(points):
        t = np.clip(np.einsum("ij,ij->i", p - a, ab) / ab2, 0.0, 1.0)
        k = int(np.argmin(np.sum((a + t[:, None] * ab - p) ** 2, axis=1)))
        out[i] = s[k] + t[k] * (s[k + 1] - s[k])
    return out
