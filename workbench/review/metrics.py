"""The numbers a reviewer reads beside a bond's pictures, as one flat row."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from workbench.evaluate import score_bond
from workbench.review.bond import ReviewBond


def bond_row(bond: ReviewBond) -> dict[str, Any]:
    """One row of the review sheet: verdict, plan figures, widths and, with truth, errors.

    Missing values are None (an illegal bond has no plan, a bond without truth no error).
    """
    r = bond.result
    grasp = r.grasp or {}
    beta = grasp.get("beta_deg")
    row: dict[str, Any] = {
        "id": bond.id,
        "legal": r.legal,
        "graspable": r.graspable,
        "reason": r.reason,
        "verdict": bond.label,
        "summed_distance_um": grasp.get("summed_distance_um"),
        "beta_max_deg": None if beta is None else float(np.max(beta)),
        "alpha_deg": None if r.alpha_rad is None else math.degrees(r.alpha_rad),
        "width_a_um": bond.widths_um.get("A"),
        "width_b_um": bond.widths_um.get("B"),
        "threshold_dn": bond.detection.views[0].threshold_dn if bond.detection.views else None,
        "truth_legal": None if bond.truth is None else bond.truth.legal,
        "truth_graspable": None if bond.truth is None else bond.truth.graspable,
        "fiber_error_um": None,
        "bond_point_error_um": None,
    }
    truth = bond.truth
    if truth is not None and truth.legal and r.fibers_um is not None:
        row["fiber_error_um"] = score_bond(
            r, truth.fibers["A"].centerline_um, truth.fibers["B"].centerline_um
        )[0]
        if r.bond_point_um is not None:
            row["bond_point_error_um"] = float(
                np.linalg.norm(r.bond_point_um - truth.bond_point_um)
            )
    return {k: _plain(v) for k, v in row.items()}


def _plain(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, np.generic):
        return value.item()
    return value
