"""Data passed between the reconstruction stages. Pixels are ``[u, v]`` (column, row)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class BondSkeleton2D:
    """One view's legal bond skeleton, split at the crossing into its two fibres (Eq. 5).

    ``fibers_px[0]`` is F = B1 ∪ (B5) ∪ B3 and ``fibers_px[1]`` is F' = B2 ∪ (B5) ∪ B4, each
    ordered from one free end through the crossing to the other free end. ``branches_px`` are
    B1..B4 in clockwise order (and B5 between two branch points), each ordered from the
    crossing outwards (B5 from the first branch point to the second).
    """

    fibers_px: tuple[np.ndarray, np.ndarray]  # each (K, 2) float64 [u, v]
    branches_px: tuple[np.ndarray, ...]  # 4 or 5 arrays, each (K, 2) float64 [u, v]
    branch_points_px: np.ndarray  # (1, 2) or (2, 2) float64
    end_points_px: np.ndarray  # (4, 2) float64, the free end of B1..B4
    crossing_px: np.ndarray  # (2,) the branch point, or the mean of the two


@dataclass(frozen=True)
class Fibers3D:
    """The two fibres of a bond reconstructed in one manipulator frame (µm).

    The ``sigma_*`` are the reconstruction's 1-sigma uncertainty per vertex and of the bond
    point (`recon.reconstruct.point_uncertainty_um`); None where unknown (e.g. true fibres).
    """

    frame: str
    fiber_a_um: np.ndarray  # (N, 3) float64, A from fibre F of C1, end to end, <= 5 µm apart
    fiber_b_um: np.ndarray  # (M, 3) float64, B from fibre F' of C1
    bond_point_um: np.ndarray  # (3,)
    sigma_a_um: np.ndarray | None = None  # (N,) µm
    sigma_b_um: np.ndarray | None = None  # (M,) µm
    sigma_bond_um: float | None = None
