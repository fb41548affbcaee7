"""Candidate sets of Eqs. (6)-(7) with each condition binding, β angles and margins."""

import numpy as np
import pytest

from grasp.conditions import beta_deg, condition_margins, fiber_candidates
from grasp.params import GraspParams

# A runs along x from -1000 to 1000 µm; B along y at x = 0 from y = 200 to 1000 (so the
# distance from A's point x to B is hypot(x, 200), unlike its distance |x| to the bond point).
A = np.c_[np.linspace(-1000, 1000, 201), np.zeros(201), np.zeros(201)]
B = np.c_[np.zeros(81), np.linspace(200, 1000, 81), np.zeros(81)]
BOND = np.zeros(3)
NONE = {"d_p_um": 0.0, "d_s_um": 0.0, "d_e_um": 0.0, "d_a_um": 0.0}


def _x_of(cand, mask):
    return cand.points_um[mask, 0]


def test_condition_2_binds_primary_and_secondary_at_their_own_distances():
    params = GraspParams(**{**NONE, "d_p_um": 120.0, "d_s_um": 300.0})
    cand = fiber_candidates(A, B, BOND, params, spacing_um=1.0)
    x = cand.points_um[:, 0]
    np.testing.assert_array_equal(cand.primary, np.abs(x) >= 120.0)
    np.testing.assert_array_equal(cand.secondary, np.abs(x) >= 300.0)


def test_condition_3_binds_at_the_distance_to_the_other_fibre():
    params = GraspParams(**{**NONE, "d_a_um": 400.0})
    cand = fiber_candidates(A, B, BOND, params, spacing_um=1.0)
    x = cand.points_um[:, 0]
    expected = np.hypot(x, 200.0) >= 400.0  # |x| >= 346.4, not |x| >= 400
    np.testing.assert_array_equal(cand.primary, expected)
    np.testing.assert_array_equal(cand.secondary, expected)
    assert _x_of(cand, cand.primary & (cand.side > 0)).min() == pytest.approx(347.0)


def test_condition_3_is_exact_between_coarse_vertices():
    # B has vertices only every 100 µm; the point x = 0 of a shifted A is 150 µm from B's
    # segment but 158 µm from its nearest vertex. Exactness must not depend on B's vertices.
    coarse_b = np.c_[np.zeros(9), np.linspace(200, 1000, 9) - 50, np.full(9, 150.0)]
    line = np.c_[np.linspace(-500, 500, 11), np.full(11, 300.0), np.zeros(11)]
    params = GraspParams(**{**NONE, "d_a_um": 151.0})
    cand = fiber_candidates(line, coarse_b, BOND, params, spacing_um=100.0)
    x = cand.points_um[:, 0]
    np.testing.assert_array_equal(cand.primary, np.hypot(x, 150.0) >= 151.0)


def test_condition_4_binds_at_the_nearer_end():
    params = GraspParams(**{**NONE, "d_e_um": 250.0})
    cand = fiber_candidates(A, B, BOND, params, spacing_um=1.0)
    x = cand.points_um[:, 0]
    np.testing.assert_array_equal(cand.primary, np.abs(x) <= 750.0)


def test_table_one_makes_condition_2_redundant():
    cand = fiber_candidates(
        A, np.c_[np.zeros(3), [-1000, 0, 1000], np.zeros(3)], BOND, GraspParams(), spacing_um=1.0
    )
    x = cand.points_um[:, 0]
    expected = (np.abs(x) >= 500.0) & (np.abs(x) <= 900.0)
    np.testing.assert_array_equal(cand.primary, expected)
    np.testing.assert_array_equal(cand.secondary, expected)
    np.testing.assert_array_equal(cand.side, np.sign(x))


def test_beta_of_primaries_and_secondary():
    primary = np.array([[-500.0, 0, 0], [500.0, 0, 0]])
    chord = np.deg2rad([10.0, 170.0, 75.0])
    np.testing.assert_allclose(beta_deg(primary, chord), [10.0, 10.0, 15.0], atol=1e-12)


def test_margins_of_a_hand_checked_grasp():
    b_full = np.c_[np.zeros(201), np.linspace(-1000, 1000, 201), np.full(201, 30.0)]
    primary = np.array([[600.0, 0, 0], [-550.0, 0, 0]])
    secondary = np.array([0.0, -700.0, 30.0])
    m = condition_margins(A, b_full, BOND, primary, secondary, GraspParams())
    np.testing.assert_allclose(m.bond_um, [500.0, 450.0, np.hypot(700, 30) - 350.0])
    np.testing.assert_allclose(
        m.adjacent_um, [np.hypot(600, 30) - 500, np.hypot(550, 30) - 500, np.hypot(700, 30) - 500]
    )
    np.testing.assert_allclose(m.end_um, [300.0, 350.0, 200.0])
    np.testing.assert_allclose(m.beta_deg, [0.0, 0.0, 0.0], atol=1e-9)
    assert m.opposite_sides
    assert m.holds()
    same_side = condition_margins(
        A, b_full, BOND, np.array([[600.0, 0, 0], [800.0, 0, 0]]), secondary, GraspParams()
    )
    assert not same_side.opposite_sides
    assert not same_side.holds()
    too_near = condition_margins(
        A, b_full, BOND, primary, np.array([0.0, -450.0, 30.0]), GraspParams()
    )
    assert too_near.adjacent_um[2] == pytest.approx(np.hypot(450, 30) - 500)
    assert not too_near.holds()
    assert too_near.holds(tol_um=50.0)
