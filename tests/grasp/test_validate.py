"""Checking a plan against true centrelines: on-fibre and condition tolerances."""

import numpy as np

from grasp._testdata import crossing_fibers
from grasp.params import GraspParams
from grasp.plan import plan_grasp
from grasp.validate import check_on_truth

TRUTH = crossing_fibers(curvature_a_per_um=1e-4, curvature_b_per_um=-2e-4)
TRUE = {"A": TRUTH.fiber_a_um, "B": TRUTH.fiber_b_um}


def test_a_plan_on_the_truth_is_valid_and_points_off_their_fibre_are_not():
    plan = plan_grasp(TRUTH, GraspParams(), None)
    assert plan.primary is not None and plan.secondary is not None
    fiber = str(plan.primary_fiber)
    check = check_on_truth(
        plan.primary, plan.secondary, fiber, TRUE, TRUTH.bond_point_um, GraspParams()
    )
    assert check.valid
    assert check.on_fiber_um.max() < 1e-6
    lifted = plan.primary + np.array([0.0, 0.0, 14.0])  # within the 15 µm allowance
    assert check_on_truth(
        lifted, plan.secondary, fiber, TRUE, TRUTH.bond_point_um, GraspParams()
    ).valid
    off = plan.primary + np.array([0.0, 0.0, 16.0])
    assert not check_on_truth(
        off, plan.secondary, fiber, TRUE, TRUTH.bond_point_um, GraspParams()
    ).valid
    other = "B" if fiber == "A" else "A"
    assert not check_on_truth(
        plan.primary, plan.secondary, other, TRUE, TRUTH.bond_point_um, GraspParams()
    ).valid


def test_conditions_on_the_truth_hold_within_the_tolerance_only():
    plan = plan_grasp(TRUTH, GraspParams(), None)
    assert plan.primary is not None and plan.secondary is not None
    fiber = str(plan.primary_fiber)
    # The optimum sits on the d_a boundary; stricter thresholds break it by 5 and by 15 µm.
    near = GraspParams(d_a_um=505.0)
    far = GraspParams(d_a_um=515.0)
    assert check_on_truth(
        plan.primary, plan.secondary, fiber, TRUE, TRUTH.bond_point_um, near
    ).valid
    assert not check_on_truth(
        plan.primary, plan.secondary, fiber, TRUE, TRUTH.bond_point_um, far
    ).valid
