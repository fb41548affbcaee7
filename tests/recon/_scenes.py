"""Hand-made stereo scenes: known 3D fibres projected through an exact synthetic rig.

Two curved fibres cross at the stage origin; the top one (B) rises smoothly over the bottom one
(A) near the crossing. Their projections are sampled densely, optionally wobbled by smooth
noise (as a thinning wobbles) and rounded to pixel centres, and cut into `BondSkeleton2D`s, so
every stereo stage can be measured against exact ground truth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.spatial import KDTree

from recon.camera import project
from recon.io.calib import Calibration
from recon.types import BondSkeleton2D
from workbench.synth.rig import SyntheticRig, random_rig


@dataclass(frozen=True)
class Scene:
    """A bond with exact 3D truth in ``frame`` and the two views' skeletons."""

    rig: SyntheticRig
    calib: Calibration
    frame: str
    fiber_a_um: np.ndarray  # (N, 3) true centreline of A in frame, 1 µm apart
    fiber_b_um: np.ndarray  # (M, 3) true centreline of B (the top fibre)
    bond_point_um: np.ndarray  # (3,) midpoint of the closest approach of A and B
    bond1: BondSkeleton2D  # C1: F = A, F' = B
    bond2: BondSkeleton2D  # C2: F = A, F' = B (callers may swap/reverse to test pairing)


def fiber_curve(
    heading_rad: float, curl_per_mm: float, s_um: np.ndarray, *, z_um: np.ndarray
) -> np.ndarray:
    """A planar curve through the origin at arc length 0 with a smoothly turning heading."""
    heading = heading_rad + curl_per_mm * s_um / 1000.0 + 0.3 * np.sin(s_um / 400.0)
    ds = np.gradient(s_um)
    x = np.cumsum(np.cos(heading) * ds)
    y = np.cumsum(np.sin(heading) * ds)
    i0 = int(np.argmin(np.abs(s_um)))
    return np.c_[x - x[i0], y - y[i0], z_um]


def make_scene(
    seed: int,
    *,
    heading_a_deg: float = 10.0,
    heading_b_deg: float = 100.0,
    height_um: float = 20.0,
    noise_px: float = 0.3,
    rounded: bool = True,
    scale: float = 1.0,
    frame: str = "N",
) -> Scene:
    """Make a crossing scene; ``rounded=False, noise_px=0`` gives exact sub-pixel projections."""
    rng = np.random.default_rng(seed)
    rig = random_rig(rng, scale=scale)
    s_a = np.arange(-float(rng.uniform(700, 1200)), float(rng.uniform(700, 1200)), 1.0)
    s_b = np.arange(-float(rng.uniform(700, 1200)), float(rng.uniform(700, 1200)), 1.0)
    thick_um = 8.0
    z_a = np.full(s_a.size, thick_um / 2)
    # The top fibre drapes over the bottom one: a smooth rise over about 100 µm each side.
    z_b = thick_um / 2 + height_um * np.exp(-0.5 * (s_b / 60.0) ** 2)
    a_stage = fiber_curve(np.deg2rad(heading_a_deg), float(rng.uniform(-0.6, 0.6)), s_a, z_um=z_a)
    b_stage = fiber_curve(np.deg2rad(heading_b_deg), float(rng.uniform(-0.6, 0.6)), s_b, z_um=z_b)
    a = rig.to_frame(frame, a_stage)
    b = rig.to_frame(frame, b_stage)
    dist, nearest = KDTree(b).query(a)
    i = int(np.argmin(dist))
    j = int(nearest[i])
    bond_point = (a[i] + b[j]) / 2
    bonds = []
    for k, camera in enumerate(("C1", "C2")):
        P = rig.P(camera, frame)
        sub = np.random.default_rng([seed, k])
        fibers = tuple(
            _skeleton_chain(project(P, f), sub, noise_px=noise_px, rounded=rounded) for f in (a, b)
        )
        bonds.append(_bond_skeleton(fibers[0], fibers[1]))
    return Scene(rig, rig.calibration(), frame, a, b, bond_point, bonds[0], bonds[1])


def _skeleton_chain(
    m_px: np.ndarray, rng: np.random.Generator, *, noise_px: float, rounded: bool
) -> np.ndarray:
    """Resample a projected curve at 0.2 px, wobble it smoothly, and make an 8-connected chain."""
    seg = np.linalg.norm(np.diff(m_px, axis=0), axis=1)
    s = np.r_[0.0, np.cumsum(seg)]
    t = np.arange(0.0, s[-1], 0.2)
    dense = np.c_[np.interp(t, s, m_px[:, 0]), np.interp(t, s, m_px[:, 1])]
    if noise_px > 0:
        wobble = gaussian_filter1d(rng.normal(0, 1, dense.shape), 25.0, axis=0)
        dense = dense + noise_px * wobble / wobble.std(axis=0)
    if not rounded:
        return dense[::5].copy()
    pix = np.round(dense)
    keep = np.r_[True, np.any(np.diff(pix, axis=0) != 0, axis=1)]
    pix = pix[keep]
    # Drop back-and-forth steps (a, b, a) so the chain is a simple path like a thinned skeleton.
    out = [pix[0]]
    for p in pix[1:]:
        if len(out) >= 2 and np.array_equal(p, out[-2]):
            out.pop()
        else:
            out.append(p)
    return np.array(out, dtype=np.float64)


def _bond_skeleton(f: np.ndarray, g: np.ndarray) -> BondSkeleton2D:
    """Cut two chains at their closest pixels into a `BondSkeleton2D` (branches not sorted)."""
    dist, nearest = KDTree(g).query(f)
    i = int(np.argmin(dist))
    j = int(nearest[i])
    crossing = (f[i] + g[j]) / 2
    branches = (f[: i + 1][::-1].copy(), g[: j + 1][::-1].copy(), f[i:].copy(), g[j:].copy())
    return BondSkeleton2D(
        fibers_px=(f, g),
        branches_px=branches,
        branch_points_px=crossing[None, :],
        end_points_px=np.array([b[-1] for b in branches]),
        crossing_px=crossing,
    )


def swap_and_reverse(bond: BondSkeleton2D, *, swap: bool, reverse: bool) -> BondSkeleton2D:
    """Return ``bond`` with F and F' exchanged and/or run backwards, as sorting may leave them."""
    f, g = bond.fibers_px
    if swap:
        f, g = g, f
    if reverse:
        f, g = f[::-1].copy(), g[::-1].copy()
    return BondSkeleton2D(
        (f, g), bond.branches_px, bond.branch_points_px, bond.end_points_px, bond.crossing_px
    )


__all__ = ["Scene", "make_scene", "random_rig", "swap_and_reverse"]
