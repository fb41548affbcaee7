"""Grasp search: hand-checked optima, each condition failing by 1 µm, and brute force parity."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from grasp._testdata import crossing_fibers, random_fibers
from grasp.conditions import condition_margins, fiber_candidates
from grasp.params import GraspParams
from grasp.search import search_grasp, search_grasp_brute_force
from recon.polyline import polyline_distance_um

NONE = {"d_p_um": 0.0, "d_s_um": 0.0, "d_e_um": 0.0, "d_a_um": 0.0}


def _cross(extent_a_um: float, extent_b_um: float | None = None, angle_deg: float = 90.0):
    """Straight fibres on z = 0 crossing at the origin (the bond point), A along x."""
    extent_b_um = extent_a_um if extent_b_um is None else extent_b_um
    t_a = np.linspace(-extent_a_um, extent_a_um, 401)
    t_b = np.linspace(-extent_b_um, extent_b_um, 401)
    c, s = np.cos(np.deg2rad(angle_deg)), np.sin(np.deg2rad(angle_deg))
    a = np.c_[t_a, np.zeros_like(t_a), np.zeros_like(t_a)]
    b = np.c_[c * t_b, s * t_b, np.zeros_like(t_b)]
    return a, b, np.zeros(3)


def test_table_one_optimum_of_a_straight_cross_is_set_by_condition_3():
    a, b, bond = _cross(1000.0)
    out = search_grasp(a, b, bond, GraspParams())
    assert out.reason is None and out.choice is not None
    choice = out.choice
    assert choice.primary_fiber == "A"  # B primary ties; A is tried first
    np.testing.assert_allclose(np.sort(choice.primary_um[:, 0]), [-500.0, 500.0], atol=1e-9)
    np.testing.assert_allclose(np.abs(choice.secondary_um[:2]), [0.0, 500.0], atol=1e-9)
    assert choice.summed_distance_um == pytest.approx(1500.0)
    np.testing.assert_allclose(choice.chord_rad, [0.0, 0.0, np.pi / 2], atol=1e-12)


def test_condition_2_sets_the_optimum_when_fibres_may_be_grasped_close():
    a, b, bond = _cross(1000.0)
    out = search_grasp(a, b, bond, GraspParams(d_a_um=0.0))
    assert out.choice is not None
    # Primaries at d_p = 100 on each side, secondary at d_s = 350.
    assert out.choice.summed_distance_um == pytest.approx(100 + 100 + 350)


@pytest.mark.parametrize(
    ("params", "reason"),
    [
        ({**NONE, "d_p_um": 300.0}, "no-primary-points"),
        ({**NONE, "d_p_um": 100.0, "d_s_um": 300.0}, "no-secondary-point"),
        ({**NONE, "d_a_um": 300.0}, "no-primary-points"),
        ({**NONE, "d_e_um": 300.0}, "no-primary-points"),
    ],
)
def test_a_threshold_1_um_past_the_geometry_makes_the_bond_ungraspable(params, reason):
    a, b, bond = _cross(300.0)
    key = next(k for k, v in params.items() if v == 300.0)
    ok = search_grasp(a, b, bond, GraspParams(**{**params, key: 299.0}))
    assert ok.choice is not None and ok.reason is None
    bad = search_grasp(a, b, bond, GraspParams(**{**params, key: 301.0}))
    assert bad.choice is None and bad.reason == reason


def test_fibres_1_um_too_short_for_table_one_are_ungraspable():
    # Table I needs d_a + d_e = 600 µm of fibre beyond the bond on each side of the primary.
    assert search_grasp(*_cross(601.0), GraspParams()).choice is not None
    assert search_grasp(*_cross(599.0), GraspParams()).reason == "no-primary-points"
    # Long enough primary fibre, secondary fibre 1 µm too short.
    assert search_grasp(*_cross(601.0, 599.0), GraspParams()).reason == "no-secondary-point"


def test_condition_5_rejects_a_crossing_1_degree_too_oblique():
    # Crossing at 60 degrees: the secondary's β is 90 - 60 = 30 either way round.
    a, b, bond = _cross(1000.0, angle_deg=60.0)
    assert search_grasp(a, b, bond, GraspParams(gamma_deg=31.0)).choice is not None
    out = search_grasp(a, b, bond, GraspParams(gamma_deg=29.0))
    assert out.choice is None and out.reason == "no-straight-combination"


def test_pruned_search_finds_the_brute_force_optimum_on_coarse_skeletons():
    rng = np.random.default_rng(11)
    outcomes = set()
    for _ in range(30):
        fibers = random_fibers(rng)
        params = GraspParams(
            gamma_deg=rng.uniform(8.0, 45.0),
            d_a_um=rng.uniform(100.0, 600.0),
            d_p_um=rng.uniform(50.0, 400.0),
            d_s_um=rng.uniform(100.0, 500.0),
        )
        args = (fibers.fiber_a_um, fibers.fiber_b_um, fibers.bond_point_um, params)
        fast = search_grasp(*args, spacing_um=25.0)
        slow = search_grasp_brute_force(*args, spacing_um=25.0)
        assert fast.reason == slow.reason
        outcomes.add(fast.reason)
        if fast.choice is not None and slow.choice is not None:
            assert fast.choice.summed_distance_um == pytest.approx(slow.choice.summed_distance_um)
            assert fast.choice.primary_fiber == slow.choice.primary_fiber
            np.testing.assert_allclose(fast.choice.primary_um, slow.choice.primary_um)
            np.testing.assert_allclose(fast.choice.secondary_um, slow.choice.secondary_um)
    assert {None, "no-primary-points", "no-straight-combination"} <= outcomes


@settings(max_examples=25, deadline=None, derandomize=True)
@given(
    seed=st.integers(0, 2**32 - 1),
    gamma_deg=st.floats(10.0, 45.0),
    d_a_um=st.floats(150.0, 600.0),
    d_e_um=st.floats(0.0, 200.0),
)
def test_every_returned_point_satisfies_every_condition(seed, gamma_deg, d_a_um, d_e_um):
    fibers = random_fibers(np.random.default_rng(seed))
    params = GraspParams(gamma_deg=gamma_deg, d_a_um=d_a_um, d_e_um=d_e_um)
    out = search_grasp(
        fibers.fiber_a_um, fibers.fiber_b_um, fibers.bond_point_um, params, spacing_um=2.0
    )
    if out.choice is None:
        return
    c = out.choice
    prim, sec = (
        (fibers.fiber_a_um, fibers.fiber_b_um)
        if c.primary_fiber == "A"
        else (fibers.fiber_b_um, fibers.fiber_a_um)
    )
    assert polyline_distance_um(c.primary_um, prim).max() < 1e-9
    assert polyline_distance_um(c.secondary_um, sec)[0] < 1e-9
    m = condition_margins(prim, sec, fibers.bond_point_um, c.primary_um, c.secondary_um, params)
    assert m.holds(tol_um=1e-9, tol_deg=1e-9), m
    points = np.vstack([c.primary_um, c.secondary_um])
    total = np.linalg.norm(points - fibers.bond_point_um, axis=1).sum()
    assert c.summed_distance_um == pytest.approx(total, rel=1e-12)


def test_the_other_fibre_is_primary_when_one_side_of_the_first_is_too_short():
    # A reaches only 300 µm before the bond: no primary there, so B is the primary fibre and
    # the secondary lies on A's long side.
    fibers = crossing_fibers(extent_a_um=(300.0, 2000.0), extent_b_um=(1000.0, 1000.0))
    out = search_grasp(fibers.fiber_a_um, fibers.fiber_b_um, fibers.bond_point_um, GraspParams())
    assert out.choice is not None
    assert out.choice.primary_fiber == "B"
    assert out.choice.secondary_um[0] == pytest.approx(500.0, abs=1.0)
    np.testing.assert_allclose(np.sort(out.choice.primary_um[:, 1]), [-500.0, 500.0], atol=1.0)


def _signed_deg(choice) -> np.ndarray:
    """The signed β's of a choice: each section against the primaries' line, the secondary's
    against its perpendicular, degrees."""
    d = choice.primary_um[1, :2] - choice.primary_um[0, :2]
    line = np.arctan2(d[1], d[0])
    signed = np.mod(choice.chord_rad - line - [0.0, 0.0, np.pi / 2] + np.pi / 2, np.pi) - np.pi / 2
    return np.rad2deg(signed)


def _jaw_worst_deg(choice) -> tuple[float, float]:
    """The largest section-to-jaw angle after Eq. (9)'s turn (the largest β) and after the
    aligned turn (half the spread of the signed β's), degrees."""
    signed = _signed_deg(choice)
    return float(np.abs(signed).max()), float(np.ptp(signed) / 2)


def _jaw_measure_deg(choice, turn: str) -> float:
    """What ``jaw_tolerance_deg`` bounds after ``turn``: the largest angle (Eq. (9)'s turn, the
    aligned one) or the root mean square angle (the least-squares turn), degrees."""
    eq9, aligned = _jaw_worst_deg(choice)
    return {"eq9": eq9, "aligned": aligned, "least-squares": float(np.std(_signed_deg(choice)))}[
        turn
    ]


@pytest.mark.parametrize(
    ("turn", "edge_deg"),
    # β = (0, 0, 24): after the aligned turn 12 each; after the least-squares turn (8, 8, 16),
    # 11.31 degrees RMS.
    [("eq9", 24.0), ("aligned", 12.0), ("least-squares", float(np.sqrt(128.0)))],
)
def test_the_jaw_tolerance_refuses_a_66_degree_cross_1_degree_past_its_edge(turn, edge_deg):
    a, b, bond = _cross(1000.0, angle_deg=66.0)
    paper = search_grasp(a, b, bond, GraspParams())
    assert paper.choice is not None
    assert _jaw_worst_deg(paper.choice) == pytest.approx((24.0, 12.0))
    ok = search_grasp(a, b, bond, GraspParams(turn=turn, jaw_tolerance_deg=edge_deg + 1.0))
    assert ok.choice is not None
    np.testing.assert_allclose(ok.choice.secondary_um, paper.choice.secondary_um)
    bad = search_grasp(a, b, bond, GraspParams(turn=turn, jaw_tolerance_deg=edge_deg - 1.0))
    assert bad.choice is None and bad.reason == "no-straight-combination"


def _kinked_secondary():
    """A straight along x (2 mm); B through the bond at 66 degrees to A for 700 µm on +y,
    then bending onto y (perpendicular to A) for 1 mm more; 300 µm of B on -y, too short to
    be a primary fibre (d_a + d_e = 600 µm)."""
    t = np.linspace(-1000.0, 1000.0, 2001)
    a = np.c_[t, np.zeros_like(t), np.zeros_like(t)]
    u = np.array([np.cos(np.deg2rad(66.0)), np.sin(np.deg2rad(66.0)), 0.0])
    kink = 700.0 * u
    b = np.vstack(
        [np.linspace(-300.0, 700.0, 1001)[:, None] * u,
         kink + np.linspace(1.0, 1000.0, 1000)[:, None] * [0.0, 1.0, 0.0]]
    )  # fmt: skip
    return a, b, np.zeros(3), kink


def test_the_jaw_tolerance_takes_the_secondary_past_the_kink_where_it_lies_across_the_jaws():
    a, b, bond, kink = _kinked_secondary()
    # The paper's plan: primaries where A is d_a from B's straight part, at 500 / sin 66 on
    # each side, and the secondary where B is d_a from A, 500 / sin 66 along B: β_s = 24.
    p = 500.0 / np.sin(np.deg2rad(66.0))
    paper = search_grasp(a, b, bond, GraspParams())
    assert paper.choice is not None and paper.choice.primary_fiber == "A"
    assert np.sort(paper.choice.primary_um[:, 0]) == pytest.approx([-p, p], abs=1.0)
    assert np.linalg.norm(paper.choice.secondary_um) == pytest.approx(p, abs=1.0)
    assert _jaw_worst_deg(paper.choice) == pytest.approx((24.0, 12.0), abs=0.1)
    # A tolerance of 0.1 degree after the aligned turn: the secondary's section may lie at
    # most 0.2 degree off A's perpendicular. The section centred k µm before the end of the
    # kink's 100 µm (so 100 - k µm past the kink) has k µm of B's 66-degree part in it:
    # atan(k cos 66 / (200 - k + k sin 66)) off y, 0.117 degree at k = 1, 0.233 at k = 2.
    rig = search_grasp(a, b, bond, GraspParams(turn="aligned", jaw_tolerance_deg=0.1))
    assert rig.choice is not None
    np.testing.assert_allclose(rig.choice.primary_um, paper.choice.primary_um)
    chosen = kink + np.array([0.0, 99.0, 0.0])
    np.testing.assert_allclose(rig.choice.secondary_um, chosen, atol=1e-6)
    k = 1.0
    off = np.rad2deg(np.arctan2(k * np.cos(np.deg2rad(66.0)), 200 - k + k * np.sin(np.deg2rad(66))))
    assert _jaw_worst_deg(rig.choice) == pytest.approx((off, off / 2), abs=1e-6)
    # It costs the distance from the paper's secondary to this one, to the bond point.
    extra = np.linalg.norm(chosen) - np.linalg.norm(paper.choice.secondary_um)
    assert rig.choice.summed_distance_um - paper.choice.summed_distance_um == pytest.approx(extra)


def test_a_section_bent_within_itself_is_no_candidate_with_a_straightness_bound():
    a, b, bond, kink = _kinked_secondary()
    # 50 µm past the kink the section holds 50 µm of B's 66-degree part: its chord lies 5.9
    # degrees off y, its middle quarter (25-75 µm past the kink) on y. 90 µm past, 1.2 degrees.
    at = {
        m: int(np.argmin(np.linalg.norm(b - kink - np.array([0.0, m, 0.0]), axis=1)))
        for m in (50, 90)
    }
    for straightness, expected in ((90.0, [True, True]), (3.0, [False, True])):
        params = GraspParams(straightness_deg=straightness)
        cand = fiber_candidates(b, a, bond, params, spacing_um=1.0)
        k = [int(np.argmin(np.linalg.norm(cand.points_um - b[at[m]], axis=1))) for m in (50, 90)]
        assert cand.secondary[k].tolist() == expected
    chord = np.rad2deg(np.pi / 2 - cand.chord_rad[k])
    assert chord == pytest.approx([5.93, 1.17], abs=0.01)


@pytest.mark.parametrize(
    ("turn", "past_kink_um"),
    # Everything but the secondary's section lies on its jaws' direction, so the best alignment
    # is 0 and the resolution (1 degree) bounds the secondary's angle: by 1 degree ("eq9"), by
    # 2 (half the spread, "aligned"), by 3 / sqrt(2) = 2.12 (the RMS of (0, 0, β_s) is
    # |β_s| sqrt(2) / 3, "least-squares"). With k µm of the 66-degree part in the section its
    # angle is atan(k cos 66 / (200 - k + k sin 66)): 0.93 at k = 8 (1.04 at 9), 1.99 at 17
    # (2.11 at 18), 2.11 at 18 (2.23 at 19); the nearest such section is 100 - k past the kink.
    [("eq9", 92.0), ("aligned", 83.0), ("least-squares", 82.0)],
)
def test_the_alignment_first_takes_the_nearest_secondary_within_a_degree_of_the_best(
    turn, past_kink_um
):
    a, b, bond, kink = _kinked_secondary()
    paper = search_grasp(a, b, bond, GraspParams())
    rig = search_grasp(a, b, bond, GraspParams(turn=turn, objective="alignment"))
    assert rig.choice is not None and paper.choice is not None
    np.testing.assert_allclose(rig.choice.primary_um, paper.choice.primary_um)
    np.testing.assert_allclose(
        rig.choice.secondary_um, kink + np.array([0.0, past_kink_um, 0.0]), atol=1e-6
    )
    assert _jaw_measure_deg(rig.choice, turn) <= 1.0 + 1e-9
    # A coarser resolution lets the secondary come nearer the bond, still past the kink.
    coarse = search_grasp(
        a, b, bond, GraspParams(turn=turn, objective="alignment", align_resolution_deg=1.5)
    )
    assert coarse.choice is not None
    assert coarse.choice.summed_distance_um < rig.choice.summed_distance_um
    assert (
        _jaw_measure_deg(coarse.choice, turn) <= 1.5 + 1e-9 < _jaw_measure_deg(paper.choice, turn)
    )
    # With the resolution at 90 degrees every admissible plan counts as aligned as well: the
    # paper's plan.
    loose = search_grasp(
        a, b, bond, GraspParams(turn=turn, objective="alignment", align_resolution_deg=90.0)
    )
    assert loose.choice is not None
    np.testing.assert_allclose(loose.choice.secondary_um, paper.choice.secondary_um)


def test_pruned_search_with_a_jaw_tolerance_finds_the_brute_force_optimum():
    rng = np.random.default_rng(12)
    outcomes = set()
    for _ in range(45):
        fibers = random_fibers(rng)
        params = GraspParams(
            gamma_deg=rng.uniform(15.0, 45.0),
            d_a_um=rng.uniform(100.0, 600.0),
            turn=str(rng.choice(["eq9", "aligned", "least-squares"])),  # type: ignore[arg-type]
            jaw_tolerance_deg=rng.uniform(2.0, 20.0),
            objective=str(rng.choice(["distance", "alignment"])),  # type: ignore[arg-type]
            align_resolution_deg=rng.uniform(0.0, 3.0),
        )
        args = (fibers.fiber_a_um, fibers.fiber_b_um, fibers.bond_point_um, params)
        fast = search_grasp(*args, spacing_um=25.0)
        slow = search_grasp_brute_force(*args, spacing_um=25.0)
        assert fast.reason == slow.reason
        outcomes.add(fast.reason)
        if fast.choice is not None and slow.choice is not None:
            assert fast.choice.summed_distance_um == pytest.approx(slow.choice.summed_distance_um)
            np.testing.assert_allclose(fast.choice.secondary_um, slow.choice.secondary_um)
            assert _jaw_measure_deg(fast.choice, params.turn) <= params.jaw_tolerance_deg + 1e-9
            outcomes.add(params.objective)
    assert {None, "no-straight-combination", "distance", "alignment"} <= outcomes
