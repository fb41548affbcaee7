"""Where a view's skeleton of one fibre cannot be trusted: the junction of the two silhouettes.

Near the crossing the two fibres' silhouettes merge into one blob. Inside the top fibre's
silhouette the lower fibre is hidden, and the skeleton of the blob follows neither fibre: the
concave corners where the edges of the two fibres meet pull its branches into a junction.
A point of either fibre nearer the other's centreline than the sum of the two half-widths
(plus a margin for the blur) has the other fibre's silhouette touching its own and gives no
observation in that view. The lower fibre is hidden there in every view (the stage axis is
nearly parallel to the optical axes, so a turn does not look under the top fibre); both
fibres are bridged over the junction from their visible stretches (`reconstruct.centreline`).

The reach was chosen on a development set (seed 5150, 8 bonds) among the other fibre's
half-width plus 3 or 6 px and the sum of both plus 2 px: the sum gave the smallest bond-height
error (docs/benchmarks.md, issue 11).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import KDTree

from recon.edt import background_distance_of


def half_widths_px(binary: np.ndarray, fibers_px: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """The median half-width (px) of each fibre of one view's mask, (2,).

    At a centreline pixel the distance to the nearest background pixel centre is the
    half-width plus half a pixel; the median ignores the widening at the crossing. Only the
    fibres' bounding box (with a margin) is transformed.
    """
    both = np.concatenate(fibers_px)
    h, w = binary.shape
    margin = 64
    x0, y0 = (max(int(v) - margin, 0) for v in both.min(axis=0))
    x1, y1 = (int(v) + margin + 1 for v in both.max(axis=0))
    x1, y1 = min(x1, w), min(y1, h)
    crop = np.zeros((y1 - y0 + 2, x1 - x0 + 2), dtype=bool)  # a background frame around
    crop[1:-1, 1:-1] = binary[y0:y1, x0:x1]
    distance = background_distance_of(crop, (x0 - 1, y0 - 1))
    out = []
    for fiber in fibers_px:
        cols = np.clip(np.rint(fiber[:, 0]), 0, w - 1)
        rows = np.clip(np.rint(fiber[:, 1]), 0, h - 1)
        out.append(max(float(np.median(distance.at(np.c_[cols, rows]))) - 0.5, 0.5))
    return np.array(out)


def in_junction(points_px: np.ndarray, other_px: np.ndarray, *, reach_px: float) -> np.ndarray:
    """Which of the (n, 2) points (NaN allowed) lie within ``reach_px`` of the other fibre."""
    points = np.asarray(points_px, dtype=np.float64)
    seen = ~np.isnan(points[:, 0])
    out = np.zeros(len(points), dtype=bool)
    if seen.any():
        out[seen] = np.asarray(KDTree(other_px).query(points[seen])[0]) < reach_px
    return out
