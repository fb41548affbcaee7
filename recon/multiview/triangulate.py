"""Triangulation of one point from any number of views (Eq. 4 with more equation pairs)."""

from __future__ import annotations

import numpy as np

from recon.camera import project

MAX_RESIDUAL_PX = 2.0  # an observation further than this from the solved point's image is dropped
MIN_VIEWS = 3


def triangulate_tracks(
    Ps: np.ndarray, obs_px: np.ndarray, hint_um: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Solve every track over all the views that see it, by linear least squares.

    Each view gives the two DLT rows of Eq. (4), normalised so that each weighs by pixel
    error; the point is solved relative to ``hint_um`` (inhomogeneous least squares, as
    `recon.camera.triangulate`).

    Parameters
    ----------
    Ps : (V, 3, 4) camera matrices.
    obs_px : (V, n, 2) observations, NaN where a view does not see the track.
    hint_um : (n, 3) a point near each track's (e.g. on the sample plane).

    Returns
    -------
    points : (n, 3) µm, NaN where fewer than two views see the track.
    rms_px : (n,) RMS reprojection residual over the views used.
    views : (n,) number of views used.
    """
    seen = ~np.isnan(obs_px[:, :, 0])  # (V, n)
    u = np.nan_to_num(obs_px[:, :, 0])[:, :, None]
    v = np.nan_to_num(obs_px[:, :, 1])[:, :, None]
    r1 = u * Ps[:, None, 2] - Ps[:, None, 0]  # (V, n, 4)
    r2 = v * Ps[:, None, 2] - Ps[:, None, 1]
    rows = np.concatenate([r1, r2], axis=0)  # (2V, n, 4)
    weight = np.concatenate([seen, seen], axis=0)[:, :, None]
    norm = np.linalg.norm(rows[:, :, :3], axis=2, keepdims=True)
    rows = np.where(weight, rows / np.where(norm > 0, norm, 1.0), 0.0)
    M = np.transpose(rows[:, :, :3], (1, 0, 2))  # (n, 2V, 3)
    b = -np.transpose(rows[:, :, 3], (1, 0))  # (n, 2V)
    b = b - np.einsum("nkj,nj->nk", M, hint_um)
    MtM = np.einsum("nkj,nkl->njl", M, M)
    Mtb = np.einsum("nkj,nk->nj", M, b)
    views = seen.sum(axis=0)
    points = np.full((obs_px.shape[1], 3), np.nan)
    solvable = views >= 2
    points[solvable] = (
        hint_um[solvable] + np.linalg.solve(MtM[solvable], Mtb[solvable][..., None])[..., 0]
    )
    rms = np.full(obs_px.shape[1], np.nan)
    if solvable.any():
        residual = np.stack(
            [
                np.linalg.norm(project(P, points[solvable]) - o[solvable], axis=1)
                for P, o in zip(Ps, obs_px, strict=True)
            ]
        )  # (V, n_solvable)
        used = seen[:, solvable]
        rms[solvable] = np.sqrt(np.nanmean(np.where(used, residual**2, np.nan), axis=0))
    return points, rms, views


def robust_tracks(
    Ps: np.ndarray,
    obs_px: np.ndarray,
    hint_um: np.ndarray,
    *,
    max_residual_px: float = MAX_RESIDUAL_PX,
    min_views: int = MIN_VIEWS,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`triangulate_tracks`, then again without each observation further than
    ``max_residual_px`` from its point's image; tracks left with fewer than ``min_views``
    views are NaN. Returns the points, the final RMS residual and the observations kept
    (V, n, 2)."""
    points, _, _ = triangulate_tracks(Ps, obs_px, hint_um)
    kept = obs_px.copy()
    ok = ~np.isnan(points[:, 0])
    for k, P in enumerate(Ps):
        residual = np.full(len(points), np.inf)
        residual[ok] = np.linalg.norm(project(P, points[ok]) - obs_px[k, ok], axis=1)
        kept[k, ~(residual <= max_residual_px)] = np.nan
    points, rms, views = triangulate_tracks(Ps, kept, hint_um)
    weak = views < max(min_views, MIN_VIEWS)
    points[weak] = np.nan
    rms[weak] = np.nan
    kept[:, weak] = np.nan
    return points, rms, kept
