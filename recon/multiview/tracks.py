"""Tracks of fibre points through a sweep: each point of the reference view (C1 at angle 0)
followed along its epipolar line into every other view where the bond was seen.

Which of a view's two skeleton fibres is A and which B is decided as the paper pairs C1 and C2
(III.B), with the sweep's geometry in place of t_c: the reference fibres laid on the sample
plane and projected into the view, then the cheaper of the two assignments by mean
nearest-neighbour distance. Along a fibre, the reference point's epipolar line is crossed with
the view's fibre (`recon.correspond.epipolar.epipolar_crossings`) near where the sample-plane
prediction falls; a crossing at a shallow angle to the fibre is dropped, since there a pixel of
error moves the point far along the fibre. The turns give the epipolar lines new directions,
so a stretch that runs along the lines of the stereo pair is crossed cleanly in other views.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import KDTree

from recon.camera import project, rays_at_height
from recon.correspond.epipolar import epipolar_crossings, fundamental_matrix
from recon.polyline import point_at

MAX_JUMP_PX = 40.0  # depth off the sample plane shifts a point by at most this along the fibre
MIN_ANGLE_DEG = 20.0  # shallowest crossing of epipolar line and fibre kept


def assign_fibers(
    ref_fibers_px: tuple[np.ndarray, np.ndarray],
    P_ref: np.ndarray,
    view_fibers_px: tuple[np.ndarray, np.ndarray],
    P_view: np.ndarray,
    *,
    plane_z_um: float,
) -> tuple[tuple[np.ndarray, np.ndarray], float]:
    """The view's fibres ordered as the reference's (A, B), and the chosen cost (mean px)."""
    predicted = [
        project(P_view, rays_at_height(P_ref, f, np.full(len(f), plane_z_um)))
        for f in ref_fibers_px
    ]
    cost = np.array(
        [[float(np.mean(KDTree(v).query(p)[0])) for v in view_fibers_px] for p in predicted]
    )
    straight, swapped = cost[0, 0] + cost[1, 1], cost[0, 1] + cost[1, 0]
    if straight <= swapped:
        return view_fibers_px, straight / 2
    return (view_fibers_px[1], view_fibers_px[0]), swapped / 2


def track_fiber(
    ref_px: np.ndarray,
    P_ref: np.ndarray,
    others: list[tuple[np.ndarray, np.ndarray]],
    *,
    plane_z_um: float,
    max_jump_px: float = MAX_JUMP_PX,
    min_angle_deg: float = MIN_ANGLE_DEG,
) -> np.ndarray:
    """Where each reference point is seen in every other view, (V, n, 2) px, NaN where not.

    Parameters
    ----------
    ref_px : (n, 2) the reference fibre, smoothed and sampled about a pixel apart.
    P_ref : (3, 4) the reference view's matrix.
    others : per other view its (3, 4) matrix and its (m, 2) fibre, sampled likewise.
    plane_z_um : height of the sample plane in the matrices' frame (the first guess).
    """
    on_plane = rays_at_height(P_ref, ref_px, np.full(len(ref_px), plane_z_um))
    obs = np.full((len(others), len(ref_px), 2), np.nan)
    for k, (P, fiber) in enumerate(others):
        _, guess = KDTree(fiber).query(project(P, on_plane))
        F = fundamental_matrix(P_ref, P)
        j, sin_angle = epipolar_crossings(
            ref_px, fiber, F, np.asarray(guess, float), max_jump=max_jump_px
        )
        keep = np.nonzero(sin_angle >= np.sin(np.deg2rad(min_angle_deg)))[0]
        obs[k, keep] = point_at(fiber, j[keep])
    return obs
