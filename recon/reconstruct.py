"""3D fibres from pixel pairs: triangulation (Eq. 4), smoothing, resampling, bond point, export.

With the platform's cameras 8-15 degrees apart, one pixel of disparity is about 10 µm of
height, so the triangulated z is about ten times noisier than x and y. Each fibre is therefore
smoothed along its length with two length scales: a short one for x and y (the skeleton is
already smoothed in 2D) and a longer one for z, about a fibre width. A fibre 20-40 µm wide and a
few µm thick cannot bend out of plane over much less than its width, and the top fibre's rise
over the bottom one (a drape over the bottom fibre's width and some way beyond) stays intact.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from recon.camera import triangulate
from recon.correspond import FiberCorrespondence
from recon.io.atomic import replace_atomically
from recon.polyline import closest_approach, local_linear, resample
from recon.types import Fibers3D

if TYPE_CHECKING:
    import open3d as o3d


@dataclass(frozen=True)
class ReconstructConfig:
    """Smoothing and sampling of the triangulated fibres."""

    smooth_xy_um: float = 5.0
    """Gaussian sigma (µm along the fibre) of the local linear smoothing of x and y."""
    smooth_z_um: float = 20.0
    """Gaussian sigma (µm along the fibre) of the local linear smoothing of z."""
    spacing_um: float = 5.0
    """Largest distance (µm) between neighbouring points of an output fibre."""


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


def build_fiber(
    corr: FiberCorrespondence,
    P1: np.ndarray,
    P2: np.ndarray,
    config: ReconstructConfig,
    *,
    pixel_size_um: float,
) -> np.ndarray:
    """Triangulate, smooth and resample one fibre; (N, 3) µm, at most ``spacing_um`` apart."""
    raw = triangulate_fiber(corr, P1, P2)
    smooth = smooth_fiber(raw, corr.s1_px, config, um_per_s=pixel_size_um)
    return resample(smooth, config.spacing_um)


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
    a = build_fiber(corr_a, P1, P2, config, pixel_size_um=pixel_size_um)
    b = build_fiber(corr_b, P1, P2, config, pixel_size_um=pixel_size_um)
    bond_point, _ = closest_approach(a, b)
    return Fibers3D(frame=frame, fiber_a_um=a, fiber_b_um=b, bond_point_um=bond_point)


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
