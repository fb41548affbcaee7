"""plan_grasp on the synthetic bond generator's true centrelines and its own stage turn."""

import numpy as np
import pytest

from grasp.params import GraspParams
from grasp.plan import plan_grasp
from recon.polyline import polyline_distance_um
from recon.types import Fibers3D
from workbench.synth.bond import bond_truth, make_bond, rotate_bond
from workbench.synth.dataset import bond_generators, synth_rig


def _fibers(truth) -> Fibers3D:
    return Fibers3D(
        frame=truth.frame,
        fiber_a_um=truth.fibers["A"].centerline_um,
        fiber_b_um=truth.fibers["B"].centerline_um,
        bond_point_um=truth.bond_point_um,
    )


@pytest.mark.parametrize("k", [0, 1, 3])  # legal bonds of seed 0 that Table I can grasp
def test_predicted_points_are_where_the_synthetic_stage_turn_carries_them(k):
    rig = synth_rig(0)
    calib = rig.calibration()
    bond = make_bond(bond_generators(0, k)[0], rig, "legal")
    plan = plan_grasp(_fibers(bond_truth(bond, rig)), GraspParams(), calib)
    assert plan.graspable and plan.alpha_rad is not None
    assert plan.primary_after is not None and plan.secondary_after is not None
    np.testing.assert_allclose(plan.centring_shift_um, 0.0)
    turned = bond_truth(rotate_bond(bond, plan.alpha_rad), rig)
    other = "B" if plan.primary_fiber == "A" else "A"
    assert (
        polyline_distance_um(
            plan.primary_after, turned.fibers[plan.primary_fiber].centerline_um
        ).max()
        < 1e-6
    )
    assert polyline_distance_um(plan.secondary_after, turned.fibers[other].centerline_um)[0] < 1e-6
    # Planning again on the turned bond finds the predicted points and needs no further turn.
    again = plan_grasp(_fibers(turned), GraspParams(), calib)
    assert again.graspable and again.primary is not None and again.alpha_rad is not None
    np.testing.assert_allclose(again.primary, plan.primary_after, atol=1.0)
    np.testing.assert_allclose(again.secondary, plan.secondary_after, atol=1.0)
    assert abs(again.alpha_rad) < np.deg2rad(0.05)
