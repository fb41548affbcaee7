"""Check a grasp plan made on a reconstruction against the bond's true centrelines."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grasp.conditions import ConditionMargins, condition_margins
from grasp.params import GraspParams
from recon.polyline import polyline_distance_um

ON_FIBER_TOL_UM = 15.0
CONDITION_TOL_UM = 10.0
CONDITION_TOL_DEG = 2.0


@dataclass(frozen=True)
class TruthCheck:
    """How a plan's points fare on the true fibres."""

    primary_fiber: str  # the true fibre (``A`` or ``B`` of the truth) the primaries claim
    on_fiber_um: np.ndarray  # (3,) distance of each point to the true fibre it claims
    margins: ConditionMargins  # Conditions 2-5 measured on the true centrelines
    valid: bool  # every point on its fibre and every condition holding, within tolerance


def check_on_truth(
    primary_um: np.ndarray,
    secondary_um: np.ndarray,
    primary_fiber: str,
    true_fibers: dict[str, np.ndarray],
    true_bond_point_um: np.ndarray,
    params: GraspParams,
    *,
    on_fiber_tol_um: float = ON_FIBER_TOL_UM,
    tol_um: float = CONDITION_TOL_UM,
    tol_deg: float = CONDITION_TOL_DEG,
) -> TruthCheck:
    """Check grasp points against the truth: on their fibres, opposite sides, Conditions 2-5.

    Parameters
    ----------
    primary_um : (2, 3) and secondary_um : (3,) the plan's points, in the truth's frame.
    primary_fiber : the true fibre (``A`` or ``B``) the primaries claim to be on.
    true_fibers : true centrelines ``A`` and ``B``, (N, 3) each.
    true_bond_point_um : (3,) the true bond point.
    params : the thresholds the plan was made with.
    """
    other = "B" if primary_fiber == "A" else "A"
    prim, sec = true_fibers[primary_fiber], true_fibers[other]
    on_fiber = np.r_[
        polyline_distance_um(primary_um, prim), polyline_distance_um(secondary_um, sec)
    ]
    margins = condition_margins(prim, sec, true_bond_point_um, primary_um, secondary_um, params)
    valid = bool(np.all(on_fiber <= on_fiber_tol_um)) and margins.holds(
        tol_um=tol_um, tol_deg=tol_deg
    )
    return TruthCheck(
        primary_fiber=primary_fiber, on_fiber_um=on_fiber, margins=margins, valid=valid
    )
