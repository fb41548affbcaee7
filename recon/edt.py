"""Exact distances of mask pixels to the background, the same in every process and machine.

The nearest background pixel to a mask pixel is always one that touches the mask (8-adjacent:
a background pixel with no mask neighbour has a neighbour one step nearer to the mask pixel),
so a KD-tree over those boundary pixels answers, in float64, exactly what the Euclidean
distance transform holds at the pixels asked for. It replaces OpenCV's precise distance
transform (``cv2.DIST_MASK_PRECISE``), whose float32 result changes in its last bits with the
number of OpenCV threads and with the history of its thread pool: two processes gave a bond
widths differing in the 8th digit, so a study on Dask workers did not equal a serial one.
Only the pixels asked for are measured, which on a thin fibre mask is also cheaper than the
whole transform.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial import KDTree

_NEIGHBOURS = np.ones((3, 3), np.uint8)


@dataclass(frozen=True)
class BackgroundDistance:
    """Distance to the nearest background pixel centre of a mask's pixels (0 on background).

    Nothing beyond the mask array's edge counts as background, as in OpenCV's transform.
    """

    mask: np.ndarray  # (h, w) bool, the mask measured
    boundary: KDTree | None  # over [row, col] of the background pixels touching the mask
    origin_px: tuple[int, int]  # (u, v) in the caller's image of the mask's pixel [0, 0]

    def at(self, points_px: np.ndarray) -> np.ndarray:
        """Distance (px) at the pixels nearest to (K, 2) points ``[u, v]``, (K,) float64.

        0 on background and outside the mask array; inf on a mask with no background.
        """
        points = np.asarray(points_px, dtype=np.float64).reshape(-1, 2)
        u = np.rint(points[:, 0]).astype(np.int64) - self.origin_px[0]
        v = np.rint(points[:, 1]).astype(np.int64) - self.origin_px[1]
        h, w = self.mask.shape
        inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
        on = np.zeros(len(u), dtype=bool)
        on[inside] = self.mask[v[inside], u[inside]]
        out = np.zeros(len(u), dtype=np.float64)
        if on.any():
            if self.boundary is None:
                out[on] = np.inf
            else:
                out[on] = self.boundary.query(np.c_[v[on], u[on]])[0]
        return out


def background_distance_of(
    mask: np.ndarray, origin_px: tuple[int, int] = (0, 0)
) -> BackgroundDistance:
    """`BackgroundDistance` of an (h, w) mask whose pixel [0, 0] is ``origin_px`` (u, v)."""
    binary = np.ascontiguousarray(mask, dtype=bool)
    if binary.size == 0:
        return BackgroundDistance(binary, None, origin_px)
    grown = cv2.dilate(binary.view(np.uint8), _NEIGHBOURS, borderType=cv2.BORDER_CONSTANT)
    rows, cols = np.nonzero(grown.view(bool) & ~binary)
    boundary = KDTree(np.c_[rows, cols]) if rows.size else None
    return BackgroundDistance(binary, boundary, origin_px)
