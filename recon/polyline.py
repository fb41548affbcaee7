"""Ordered polylines (fibre centrelines, skeleton paths): arc length and even resampling."""

from __future__ import annotations

import numpy as np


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
