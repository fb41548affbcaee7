"""Pair the fibres of the two views (paper III.B, second half) and order them alike.

After sorting, C1's F need not be C2's F: the views differ mainly by the translation t_c, so
every pixel m of C1's F, moved to m - t_c, is looked up in C2's F and F' (nearest neighbours,
a KD-tree) and the assignment with the smaller summed distance wins.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from scipy.spatial import KDTree

from recon.params import PairingConfig
from recon.reasons import Reason
from recon.types import BondSkeleton2D

logger = logging.getLogger("fiberbond.pairing")


@dataclass(frozen=True)
class Pairing:
    """C2's fibres reordered to match C1's F and F', each run in its C1 partner's direction."""

    reason: Reason | None  # None, or "pairing" when ambiguous or implausible
    fibers_c2_px: tuple[np.ndarray, np.ndarray] | None  # each (K, 2): partners of C1's F, F'
    swapped: bool  # True when C1's F pairs with C2's F'
    reversed: tuple[bool, bool]  # whether each partner was reversed to run like C1's fibre
    mean_px: np.ndarray  # (2, 2) mean NN distance of C1 fibre i (rows) to C2 fibre j (columns)
    ratio: float  # cost of the chosen assignment / cost of the other (lower is clearer)


def pair_fibers(
    bond1: BondSkeleton2D,
    bond2: BondSkeleton2D,
    t_c_px: np.ndarray,
    config: PairingConfig,
    *,
    pixel_size_um: float,
) -> Pairing:
    """Pair C1's F and F' with C2's by nearest neighbours after the shift t_c (III.B).

    The paper sums distances from C1's F only; both of C1's fibres are used here, each as a mean
    over its pixels (so the longer fibre does not dominate): cost(straight) = d(F, F2) +
    d(F', F2'), cost(swapped) = d(F, F2') + d(F', F2). The pairing is ambiguous when the
    cheaper cost exceeds ``pairing_max_ratio`` times the dearer one, and implausible when a
    chosen partner's mean distance exceeds ``pairing_max_mean_um``.

    Parameters
    ----------
    bond1, bond2 : the sorted skeletons of C1 and C2.
    t_c_px : (2,) the calibration's C1 -> C2 translation (a point m of C1 is near m - t_c in C2).
    config : acceptance limits.
    pixel_size_um : µm per pixel on the sample plane, to convert the plausibility limit.
    """
    t_c = np.asarray(t_c_px, dtype=np.float64).reshape(2)
    trees = [KDTree(f) for f in bond2.fibers_px]
    mean = np.empty((2, 2))
    for i, fiber in enumerate(bond1.fibers_px):
        for j, tree in enumerate(trees):
            dist, _ = tree.query(fiber - t_c)
            mean[i, j] = float(np.mean(dist))
    straight = mean[0, 0] + mean[1, 1]
    swapped_cost = mean[0, 1] + mean[1, 0]
    swapped = bool(swapped_cost < straight)
    chosen, other = (swapped_cost, straight) if swapped else (straight, swapped_cost)
    ratio = float(chosen / other) if other > 0 else 1.0
    order = (1, 0) if swapped else (0, 1)
    worst_px = max(mean[0, order[0]], mean[1, order[1]])
    limit_px = config.pairing_max_mean_um / pixel_size_um
    reason: Reason | None = None
    if ratio > config.pairing_max_ratio:
        logger.info("pairing ambiguous: cost ratio %.2f > %.2f", ratio, config.pairing_max_ratio)
        reason = "pairing"
    elif worst_px > limit_px:
        logger.info("pairing implausible: mean distance %.1f px > %.1f px", worst_px, limit_px)
        reason = "pairing"
    if reason is not None:
        return Pairing(reason, None, swapped, (False, False), mean, ratio)
    partners = []
    flips = []
    for i, j in enumerate(order):
        oriented, flipped = orient_like(bond1.fibers_px[i] - t_c, bond2.fibers_px[j])
        partners.append(oriented)
        flips.append(flipped)
    return Pairing(None, (partners[0], partners[1]), swapped, (flips[0], flips[1]), mean, ratio)


def orient_like(reference_px: np.ndarray, fiber_px: np.ndarray) -> tuple[np.ndarray, bool]:
    """Return ``fiber_px`` run in the direction of ``reference_px`` and whether it was reversed.

    The direction whose two end points lie nearer the reference's two end points wins.
    """
    a0, a1 = reference_px[0], reference_px[-1]
    b0, b1 = fiber_px[0], fiber_px[-1]
    keep = np.linalg.norm(a0 - b0) + np.linalg.norm(a1 - b1)
    flip = np.linalg.norm(a0 - b1) + np.linalg.norm(a1 - b0)
    if flip < keep:
        return fiber_px[::-1].copy(), True
    return fiber_px, False
