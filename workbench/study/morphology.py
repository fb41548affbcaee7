"""Bond morphology from a detection: fibre lengths, widths, curl, crossing angle, bond height.

Pure functions of arrays (the 3D centrelines and bond point, and per view the binary image
with its two 2D fibres); the study computes them from what the detection knows, and the same
functions applied to the truth's centrelines give the values the errors are measured against.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import KDTree

from recon.edt import BackgroundDistance
from recon.polyline import arc_length_um, point_at_arc_length, project_arc_length_um

TANGENT_HALF_ARC_UM = 50.0


@dataclass(frozen=True)
class Morphology:
    """The geometric columns of one legal bond (names as in the study table, µm and degrees)."""

    fiber_a_length_um: float  # along the 3D centreline, end to end
    fiber_b_length_um: float
    fiber_a_curl: float | None  # contour length over end-to-end distance, minus one (None: closed)
    fiber_b_curl: float | None
    crossing_angle_deg: float  # acute angle in the xy plane between the tangents at the bond
    bond_height_um: float  # at the bond point's xy: z of the upper centreline minus the lower
    free_length_a1_um: float  # arc from the bond point to A's first end
    free_length_a2_um: float  # ... to A's last end
    free_length_b1_um: float
    free_length_b2_um: float


@dataclass(frozen=True)
class Widths:
    """Mean and standard deviation of each fibre's width over its clear stretches (µm)."""

    fiber_a_width_um: float | None  # None when no sample lies clear of the crossing and ends
    fiber_b_width_um: float | None
    fiber_a_width_std_um: float | None
    fiber_b_width_std_um: float | None


def bond_morphology(
    fiber_a_um: np.ndarray,
    fiber_b_um: np.ndarray,
    bond_point_um: np.ndarray,
    *,
    tangent_half_arc_um: float = TANGENT_HALF_ARC_UM,
) -> Morphology:
    """Measure a bond's geometry from its two 3D centrelines and bond point.

    Parameters
    ----------
    fiber_a_um, fiber_b_um : (N, 3), (M, 3) centrelines end to end, in a frame whose z is the
        microscope's optical axis (frame N).
    bond_point_um : (3,) the bond point.
    tangent_half_arc_um : each fibre's tangent at the bond is the chord between the points
        this far along the arc on either side of the bond point (clipped at the ends).
    """
    half = tangent_half_arc_um
    bond = np.asarray(bond_point_um, dtype=np.float64)
    shapes = []
    for fiber in (fiber_a_um, fiber_b_um):
        points = np.asarray(fiber, dtype=np.float64)
        s = arc_length_um(points)
        s_bond = float(project_arc_length_um(bond, points)[0])
        ends = point_at_arc_length(points, s, np.array([s_bond - half, s_bond + half]))
        end_to_end = float(np.linalg.norm(points[-1] - points[0]))
        curl = float(s[-1] / end_to_end - 1.0) if end_to_end > 0 else None
        # the height is read where the fibre passes over (or under) the bond point's xy
        flat = np.c_[points[:, :2], np.zeros(len(points))]
        s_flat = project_arc_length_um(np.r_[bond[:2], 0.0], flat)[0]
        z_at_bond = float(np.interp(s_flat, arc_length_um(flat), points[:, 2]))
        shapes.append((float(s[-1]), curl, (ends[1] - ends[0])[:2], s_bond, z_at_bond))
    (len_a, curl_a, ta, sa, za), (len_b, curl_b, tb, sb, zb) = shapes
    cos = abs(float(ta @ tb)) / max(float(np.linalg.norm(ta) * np.linalg.norm(tb)), 1e-12)
    return Morphology(
        fiber_a_length_um=len_a,
        fiber_b_length_um=len_b,
        fiber_a_curl=curl_a,
        fiber_b_curl=curl_b,
        crossing_angle_deg=float(np.degrees(np.arccos(min(cos, 1.0)))),
        bond_height_um=abs(za - zb),
        free_length_a1_um=float(sa),
        free_length_a2_um=float(len_a - sa),
        free_length_b1_um=float(sb),
        free_length_b2_um=float(len_b - sb),
    )


def width_samples_um(
    distance: BackgroundDistance,
    fiber_px: np.ndarray,
    other_px: np.ndarray,
    *,
    pixel_size_um: float,
    clear_um: float,
) -> np.ndarray:
    """Widths of one fibre along its 2D centreline from the distance transform of the mask.

    At a centreline pixel the distance to the nearest background pixel centre is half the
    width plus half a pixel, so the width is ``2 d - 1`` px. Samples within ``clear_um`` of
    the other fibre's centreline (where the crossing widens the mask) or of either end of
    this fibre (the rounded tips, pruned spurs) are left out.

    Parameters
    ----------
    distance : distances to the background of the view's bond mask (`background_distance`).
    fiber_px, other_px : (K, 2) and (L, 2) centrelines ``[u, v]`` of the fibre and the other.
    pixel_size_um : µm per pixel of this view on the sample plane.
    clear_um : how far from the crossing and the ends a sample must be (µm).

    Returns
    -------
    (S,) widths in µm, possibly empty.
    """
    points = np.asarray(fiber_px, dtype=np.float64)
    clear_px = clear_um / pixel_size_um
    s = arc_length_um(points)
    keep = (s >= clear_px) & (s <= s[-1] - clear_px)
    keep &= np.asarray(KDTree(np.asarray(other_px)).query(points)[0]) > clear_px
    d = distance.at(points[keep])
    return (2.0 * d[d > 0] - 1.0) * pixel_size_um


def fiber_widths(samples_a_um: np.ndarray, samples_b_um: np.ndarray) -> Widths:
    """Mean and standard deviation of each fibre's width samples (pooled over the views)."""

    def stats(values: np.ndarray) -> tuple[float | None, float | None]:
        if values.size == 0:
            return None, None
        return float(values.mean()), float(values.std())

    (mean_a, std_a), (mean_b, std_b) = stats(samples_a_um), stats(samples_b_um)
    return Widths(mean_a, mean_b, std_a, std_b)
