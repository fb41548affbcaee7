"""Parameter sweeps of the grasp search: yield and error rate for every grid combination.

The reconstruction does not depend on the grasp parameters (Table I's γ, l, d_p, d_s, d_e,
d_a), so each bond is reconstructed once (a study's ``results/<id>.json`` hold the fibres)
and only the grasp is re-planned (`grasp.plan.plan_grasp`) per combination. With truth, every
plan is checked on the true fibres (`grasp.validate.check_on_truth`); a plan made on a bond
that is truly illegal counts as invalid.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from grasp.params import GraspParams
from grasp.plan import plan_grasp
from grasp.validate import check_on_truth
from recon.errors import InputError
from recon.io.calib import Calibration
from recon.types import Fibers3D

PARAM_NAMES = tuple(f.name for f in dataclasses.fields(GraspParams))


@dataclass(frozen=True)
class SweepBond:
    """A legal reconstructed bond and, where the dataset has it, its truth."""

    id: str
    fibers: Fibers3D
    true_fibers: dict[str, np.ndarray] | None  # "A", "B" -> (N, 3); None without a legal truth
    true_names: dict[str, str] | None  # reconstructed fibre -> the true one it is (match_to_truth)
    true_bond_point_um: np.ndarray | None  # (3,)
    has_truth: bool  # the dataset has a truth file for this bond (legal or not)


@dataclass(frozen=True)
class SweepRow:
    """One grid combination's outcome over the bonds."""

    params: GraspParams
    legal: int  # legal bonds (the same for every combination)
    graspable: int  # bonds with a plan
    yield_: float | None  # graspable / legal
    checked: int  # plans made on bonds with a truth file
    valid: int  # of those, plans valid on the true fibres
    error_rate: float | None  # (checked - valid) / checked
    table_i: bool  # the combination is the paper's Table I


def parse_grid(items: Sequence[str]) -> dict[str, tuple[float, ...]]:
    """Parse ``name=v1,v2,...`` items into {parameter: values}; names are `GraspParams` fields.

    Raises
    ------
    InputError
        An item is not ``name=values``, names no grasp parameter, repeats one, or has a value
        that is not a number.
    """
    grid: dict[str, tuple[float, ...]] = {}
    for item in items:
        name, sep, raw = item.partition("=")
        if not sep or not raw:
            raise InputError(None, f"expected NAME=V1,V2,..., got {item!r}", key="--grid")
        if name not in PARAM_NAMES:
            known = ", ".join(PARAM_NAMES)
            raise InputError(
                None, f"unknown grasp parameter {name!r}; known: {known}", key="--grid"
            )
        if name in grid:
            raise InputError(None, f"{name} given twice", key="--grid")
        try:
            grid[name] = tuple(float(v) for v in raw.split(","))
        except ValueError:
            raise InputError(None, f"{name}: expected numbers, got {raw!r}", key="--grid") from None
    return grid


def grid_params(grid: Mapping[str, Sequence[float]], base: GraspParams) -> list[GraspParams]:
    """Every combination of the grid over ``base`` (the other parameters), in grid order."""
    names = list(grid)
    return [
        dataclasses.replace(base, **dict(zip(names, values, strict=True)))
        for values in itertools.product(*(grid[n] for n in names))
    ]


def sweep_combination(
    bonds: Sequence[SweepBond], params: GraspParams, calib: Calibration | None
) -> SweepRow:
    """Re-plan every bond with ``params`` and score yield and, with truth, validity."""
    graspable = checked = valid = 0
    for bond in bonds:
        plan = plan_grasp(bond.fibers, params, calib)
        if not plan.graspable or plan.primary is None or plan.secondary is None:
            continue
        graspable += 1
        if not bond.has_truth:
            continue
        checked += 1
        if bond.true_fibers is None or bond.true_names is None or bond.true_bond_point_um is None:
            continue  # a plan on a bond that is truly illegal is an error
        claimed = bond.true_names[str(plan.primary_fiber)]
        check = check_on_truth(
            plan.primary, plan.secondary, claimed, bond.true_fibers, bond.true_bond_point_um, params
        )
        valid += check.valid
    legal = len(bonds)
    return SweepRow(
        params=params,
        legal=legal,
        graspable=graspable,
        yield_=graspable / legal if legal else None,
        checked=checked,
        valid=valid,
        error_rate=(checked - valid) / checked if checked else None,
        table_i=params == GraspParams(),
    )


def pareto_front(rows: Sequence[SweepRow]) -> list[bool]:
    """Which rows no other row beats: yield at least as high and error rate at least as low,
    one of them strictly (rows without an error rate are never on the front)."""
    scored = [(r.yield_ or 0.0, r.error_rate) for r in rows]

    def beaten(y: float, e: float) -> bool:
        return any(
            e2 is not None and y2 >= y and e2 <= e and (y2 > y or e2 < e) for y2, e2 in scored
        )

    return [e is not None and not beaten(y, e) for y, e in scored]


def sweep_records(rows: Sequence[SweepRow]) -> list[dict[str, Any]]:
    """The sweep table's rows: the parameters, then the counts, yield and error rate."""
    front = pareto_front(rows)
    return [
        {
            **dataclasses.asdict(r.params),
            "legal": r.legal,
            "graspable": r.graspable,
            "yield": r.yield_,
            "checked": r.checked,
            "valid": r.valid,
            "validity": r.valid / r.checked if r.checked else None,
            "error_rate": r.error_rate,
            "pareto": on_front,
            "table_i": r.table_i,
        }
        for r, on_front in zip(rows, front, strict=True)
    ]
