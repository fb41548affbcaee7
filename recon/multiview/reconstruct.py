"""3D centrelines of a bond from every view of a sweep (the cross-check's reconstruction)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from recon.camera import rays_at_height
from recon.multiview.occlusion import in_junction
from recon.multiview.tracks import MAX_JUMP_PX, MIN_ANGLE_DEG, assign_fibers, track_fiber
from recon.multiview.triangulate import MAX_RESIDUAL_PX, robust_tracks
from recon.multiview.views import SweepView
from recon.polyline import closest_approach, local_linear, resample, smooth_resample
from recon.types import Fibers3D

MIN_POINTS = 10  # a fibre with fewer triangulated points has no multi-view centreline


@dataclass(frozen=True)
class MultiviewConfig:
    """Parameters of the multi-view reconstruction."""

    smooth_2d_px: float = 2.0
    """Gaussian sigma of the skeletons' smoothing before tracking (px)."""
    max_jump_px: float = MAX_JUMP_PX
    """Largest distance along a view's fibre from the sample-plane prediction (px)."""
    min_angle_deg: float = MIN_ANGLE_DEG
    """Shallowest crossing of an epipolar line and a fibre that is kept (degrees)."""
    max_residual_px: float = MAX_RESIDUAL_PX
    """Largest reprojection residual of a kept observation (px)."""
    min_view_share: float = 0.5
    """A point must be seen in at least this share of the views that show the bond: near the
    fibre ends, where skeletons of different views end at different places, fewer views
    cross the fibre and the few that do are the least reliable."""
    junction_margin_px: float = -1.0
    """Observations of a fibre closer to the other fibre's centreline than the sum of the two
    half-widths plus this are dropped (`recon.multiview.occlusion`); negative: none (px).
    None by default: the views' sub-pixel centrelines (`recon.centreline`) already bridge the
    overlap from each fibre's visible edges, and dropping the junction on top of that raised
    the bond-height error (chosen on seed 7321, confirmed on seed 7331: docs/benchmarks.md)."""
    smooth_um: float = 15.0
    """Gaussian sigma of the smoothing of the triangulated points along the fibre (µm)."""
    spacing_um: float = 5.0
    """Largest spacing of the output centrelines (µm), as FORMATS.md asks."""


@dataclass(frozen=True)
class ViewSkeleton:
    """One sweep view and its skeleton's two fibres (F, F'), None where it was not legal."""

    view: SweepView
    fibers_px: tuple[np.ndarray, np.ndarray] | None
    half_widths_px: np.ndarray | None = None  # (2,) of F and F' (`occlusion.half_widths_px`)


@dataclass(frozen=True)
class MultiviewFibers:
    """The multi-view centrelines and what they were made from."""

    fibers: Fibers3D
    points_um: dict[str, np.ndarray]  # "A", "B" -> (k, 3) triangulated track points kept
    observations_px: dict[str, np.ndarray]  # "A", "B" -> (V, k, 2), NaN where not seen
    rms_px: dict[str, np.ndarray]  # "A", "B" -> (k,) RMS reprojection residual per point
    views: tuple[SweepView, ...]  # the V views of the observations (the reference first)


def reconstruct_multiview(
    skeletons: list[ViewSkeleton], *, frame: str, plane_z_um: float, config: MultiviewConfig
) -> MultiviewFibers | None:
    """Track both fibres of the reference view through the others and triangulate them.

    The reference is the first view, which must be C1 at angle 0 (fibre A is its F, as in the
    stereo result). Returns None when the reference was not legal or a fibre got fewer than
    `MIN_POINTS` points seen in three views or more.
    """
    ref = skeletons[0]
    if ref.fibers_px is None or ref.view.camera != "C1" or ref.view.angle_rad != 0.0:
        return None
    ref_fibers = tuple(smooth_resample(f, config.smooth_2d_px) for f in ref.fibers_px)
    others = []
    for item in skeletons[1:]:
        if item.fibers_px is None:
            continue
        smoothed = tuple(smooth_resample(f, config.smooth_2d_px) for f in item.fibers_px)
        ordered, _ = assign_fibers(
            (ref_fibers[0], ref_fibers[1]),
            ref.view.P,
            (smoothed[0], smoothed[1]),
            item.view.P,
            plane_z_um=plane_z_um,
        )
        others.append((item.view, ordered, _reach_px(item, config)))
    views = (ref.view, *(v for v, _, _ in others))
    fibers_of_view = [ref_fibers, *(f for _, f, _ in others)]
    reach_of_view = [_reach_px(ref, config), *(r for _, _, r in others)]
    Ps = np.stack([v.P for v in views])
    out: dict[str, dict[str, np.ndarray]] = {"points": {}, "obs": {}, "rms": {}, "line": {}}
    for index, name in enumerate(("A", "B")):
        ref_px = ref_fibers[index]
        tracked = track_fiber(
            ref_px,
            ref.view.P,
            [(v.P, fibers[index]) for v, fibers, _ in others],
            plane_z_um=plane_z_um,
            max_jump_px=config.max_jump_px,
            min_angle_deg=config.min_angle_deg,
        )
        obs = np.concatenate([ref_px[None], tracked], axis=0)
        if config.junction_margin_px >= 0:
            for k, (fibers, reach) in enumerate(zip(fibers_of_view, reach_of_view, strict=True)):
                if reach is not None:
                    hidden = in_junction(obs[k], fibers[1 - index], reach_px=reach)
                    obs[k, hidden] = np.nan
        hint = rays_at_height(ref.view.P, ref_px, np.full(len(ref_px), plane_z_um))
        points, rms, kept = robust_tracks(
            Ps, obs, hint, max_residual_px=config.max_residual_px,
            min_views=int(np.ceil(config.min_view_share * len(views))),
        )  # fmt: skip
        good = ~np.isnan(points[:, 0])
        if good.sum() < MIN_POINTS:
            return None
        out["points"][name] = points[good]
        out["obs"][name] = kept[:, good]
        out["rms"][name] = rms[good]
        out["line"][name] = centreline(points[good], np.flatnonzero(good), config)
    bond_point, _ = closest_approach(out["line"]["A"], out["line"]["B"])
    return MultiviewFibers(
        Fibers3D(frame, out["line"]["A"], out["line"]["B"], bond_point),
        out["points"],
        out["obs"],
        out["rms"],
        views,
    )


def _reach_px(item: ViewSkeleton, config: MultiviewConfig) -> float | None:
    """How near the other fibre's centreline a point of either fibre of the view is dropped:
    the sum of the half-widths (the two silhouettes touch) plus the margin."""
    if item.half_widths_px is None:
        return None
    return float(np.sum(item.half_widths_px)) + config.junction_margin_px


def centreline(points_um: np.ndarray, index: np.ndarray, config: MultiviewConfig) -> np.ndarray:
    """Smooth track points along the reference fibre and resample at most ``spacing_um`` apart.

    ``index`` (k,) is each point's sample along the reference fibre (about a pixel apart), so
    the smoothing runs along the fibre even where tracks are missing; across a stretch with
    none (the junction of the two silhouettes) the centreline is the straight chord between
    its visible ends.
    """
    s = index.astype(np.float64)
    step_um = float(np.median(np.linalg.norm(np.diff(points_um, axis=0), axis=1) / np.diff(s)))
    smooth = local_linear(s, points_um, s, config.smooth_um / max(step_um, 1e-9))
    return resample(smooth, config.spacing_um)
