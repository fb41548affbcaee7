"""3D fibres from pixel pairs: triangulation (Eq. 4), smoothing, resampling, bond point, export.

With the platform's cameras 8-15 degrees apart, one pixel of disparity is about 10 µm of
height, so the triangulated z is about ten times noisier than x and y. Each fibre is therefore
smoothed along its length with two length scales: a short one for x and y (the skeleton is
already smoothed in 2D) and a longer one for z, about a fibre width. A fibre 20-40 µm wide and a
few µm thick cannot bend out of plane over much less than its width, and the top fibre's rise
over the bottom one (a drape over the bottom fibre's width and some way beyond) stays intact.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from scipy.ndimage import gaussian_filter1d

from recon.camera import project, triangulate
from recon.correspond import FiberCorrespondence
from recon.io.atomic import replace_atomically
from recon.params import ReconstructConfig
from recon.polyline import arc_length_um, closest_approach, local_linear, resample
from recon.types import Fibers3D

if TYPE_CHECKING:
    import open3d as o3d


def triangulate_fiber(corr: FiberCorrespondence, P1: np.ndarray, P2: np.ndarray) -> np.ndarray:
    """Triangulate every pixel pair of one fibre with Eq. (4); (K, 3) µm in P1/P2's frame."""
    return triangulate(P1, P2, corr.m1_px, corr.m2_px)


def smooth_fiber(
    points_um: np.ndarray, s: np.ndarray, config: ReconstructConfig, *, um_per_s: float
) -> np.ndarray:
    """Smooth an ordered 3D fibre along its length, x/y and z with their own scales.

    Parameters
    ----------
    points_um : (K, 3) triangulated points.
    s : (K,) increasing position along the fibre (e.g. C1 arc length in px).
    config : the two smoothing scales.
    um_per_s : µm per unit of ``s``.
    """
    out = np.empty_like(points_um)
    if config.smooth_xy_um > 0:
        out[:, :2] = local_linear(s, points_um[:, :2], s, config.smooth_xy_um / um_per_s)
    else:
        out[:, :2] = points_um[:, :2]
    if config.smooth_z_um > 0:
        out[:, 2:] = local_linear(s, points_um[:, 2:], s, config.smooth_z_um / um_per_s)
    else:
        out[:, 2:] = points_um[:, 2:]
    return out


CORRELATION_PX = 3.0
"""Samples (px of arc) over which skeleton noise stays correlated: the 2D smoothing's ~2 sigma."""
DISPARITY_PX = 0.4
"""RMS disparity error of a skeleton pixel pair: 1/sqrt(12) px of quantisation in each view;
the pairs of sub-pixel centrelines carry their own (`FiberCorrespondence.disparity_sigma_px`)."""


def point_uncertainty_um(
    raw_um: np.ndarray,
    smooth_um: np.ndarray,
    corr: FiberCorrespondence,
    P1: np.ndarray,
    P2: np.ndarray,
    config: ReconstructConfig,
    *,
    pixel_size_um: float,
) -> np.ndarray:
    """1-sigma uncertainty of each smoothed point of a fibre, from its triangulation, (K,) µm.

    Three terms in quadrature, each a Gaussian-weighted local mean over the smoothing length
    of z (the noisier coordinate): the spread of the triangulated points about the local fit,
    as the standard error of that fit (its effective sample count divided by
    `CORRELATION_PX`); the reprojection residual of the matched pixel pairs (Eq. 4 solved in
    least squares: pairs off each other's epipolar line leave one), in µm on the sample plane;
    and the pair's disparity 1-sigma times the point's move for one pixel of disparity (about
    10 µm per pixel with cameras 8-15 degrees apart), which the smoothing does not average away
    where the centrelines are biased over a fibre width. That 1-sigma is the two sub-pixel
    centrelines' own in quadrature (`FiberCorrespondence.disparity_sigma_px`: 0.07 px where
    both views measured the fibre's edges, 0.35 px or more where a view bridged it, next to and
    inside the overlap), or `DISPARITY_PX` for skeleton pixels.
    """
    step = float(np.median(np.diff(corr.s1_px))) if len(corr.s1_px) > 1 else 1.0
    sigma = max(config.smooth_z_um / pixel_size_um / max(step, 1e-9), 1.0)
    spread2 = gaussian_filter1d(np.sum((raw_um - smooth_um) ** 2, axis=1), sigma, mode="nearest")
    independent = 2.0 * np.sqrt(np.pi) * sigma * step / CORRELATION_PX
    r1 = np.sum((project(P1, raw_um) - corr.m1_px) ** 2, axis=1)
    r2 = np.sum((project(P2, raw_um) - corr.m2_px) ** 2, axis=1)
    reprojection2 = gaussian_filter1d((r1 + r2) / 2, sigma, mode="nearest") * pixel_size_um**2
    # Disparity runs along the epipolar line, close to a column or a row of C2: the larger
    # of the moves for one pixel along u and along v is the move for one pixel of disparity.
    per_px = np.max(
        [
            np.linalg.norm(triangulate(P1, P2, corr.m1_px, corr.m2_px + step) - raw_um, axis=1)
            for step in (np.array([1.0, 0.0]), np.array([0.0, 1.0]))
        ],
        axis=0,
    )
    disparity_px = DISPARITY_PX if corr.disparity_sigma_px is None else corr.disparity_sigma_px
    disparity2 = gaussian_filter1d((disparity_px * per_px) ** 2, sigma, mode="nearest")
    return np.sqrt(spread2 / max(independent, 1.0) + reprojection2 + disparity2)


def build_fiber(
    corr: FiberCorrespondence,
    P1: np.ndarray,
    P2: np.ndarray,
    config: ReconstructConfig,
    *,
    pixel_size_um: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Triangulate, smooth and resample one fibre, at most ``spacing_um`` apart.

    Returns
    -------
    (N, 3) µm points and (N,) µm their uncertainty (`point_uncertainty_um`).
    """
    raw = triangulate_fiber(corr, P1, P2)
    smooth = smooth_fiber(raw, corr.s1_px, config, um_per_s=pixel_size_um)
    sigma = point_uncertainty_um(raw, smooth, corr, P1, P2, config, pixel_size_um=pixel_size_um)
    points = resample(smooth, config.spacing_um)
    s_smooth = arc_length_um(smooth)
    s_points = np.linspace(0.0, s_smooth[-1], len(points))
    return points, np.interp(s_points, s_smooth, sigma)


def reconstruct_fibers(
    corr_a: FiberCorrespondence,
    corr_b: FiberCorrespondence,
    P1: np.ndarray,
    P2: np.ndarray,
    config: ReconstructConfig,
    *,
    frame: str,
    pixel_size_um: float,
) -> Fibers3D:
    """Build A (from C1's F) and B (from F') and their bond point in ``frame`` (III.C)."""
    a, sigma_a = build_fiber(corr_a, P1, P2, config, pixel_size_um=pixel_size_um)
    b, sigma_b = build_fiber(corr_b, P1, P2, config, pixel_size_um=pixel_size_um)
    bond_point, _ = closest_approach(a, b)
    # The bond point is the midpoint of the two fibres' nearest points.
    ia = int(np.argmin(np.linalg.norm(a - bond_point, axis=1)))
    ib = int(np.argmin(np.linalg.norm(b - bond_point, axis=1)))
    sigma_bond = 0.5 * float(np.hypot(sigma_a[ia], sigma_b[ib]))
    return Fibers3D(
        frame=frame,
        fiber_a_um=a,
        fiber_b_um=b,
        bond_point_um=bond_point,
        sigma_a_um=sigma_a,
        sigma_b_um=sigma_b,
        sigma_bond_um=sigma_bond,
    )


def end_points(fibers: Fibers3D) -> np.ndarray:
    """The four fibre end points, (4, 3): A's first and last, then B's."""
    a, b = fibers.fiber_a_um, fibers.fiber_b_um
    return np.stack([a[0], a[-1], b[0], b[-1]])


def to_lineset(fibers: Fibers3D) -> o3d.geometry.LineSet:
    """An Open3D LineSet of both fibres: A red, B blue (made only here, at the edge)."""
    import open3d as o3d

    a, b = fibers.fiber_a_um, fibers.fiber_b_um
    points = np.concatenate([a, b]).astype(np.float64)
    ia = np.arange(len(a) - 1)
    ib = np.arange(len(b) - 1) + len(a)
    lines = np.concatenate([np.c_[ia, ia + 1], np.c_[ib, ib + 1]]).astype(np.int32)
    colours = np.concatenate(
        [np.tile([0.85, 0.1, 0.1], (len(ia), 1)), np.tile([0.1, 0.2, 0.85], (len(ib), 1))]
    )
    lineset = o3d.geometry.LineSet(
        o3d.utility.Vector3dVector(points), o3d.utility.Vector2iVector(lines)
    )
    lineset.colors = o3d.utility.Vector3dVector(colours)
    return lineset


def write_lineset_ply(path: str | Path, fibers: Fibers3D) -> Path:
    """Write both fibres as a PLY line set, atomically (a temporary file, then a rename)."""
    import open3d as o3d

    path = Path(path)

    def write(tmp: Path) -> None:
        if not o3d.io.write_line_set(tmp, to_lineset(fibers), write_ascii=False):
            raise OSError(f"Open3D could not write {path}")

    return replace_atomically(path, write)
