"""plan_grasp end to end on a synthetic rig: turn, targets, centring, frames, invariance."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from grasp._testdata import crossing_fibers, moved, random_fibers
from grasp.align import aligned_turn_rad, in_view, jaw_misalign_rad, rotation_z, turn_points
from grasp.params import GraspParams
from grasp.plan import (
    grasp_sections_rad,
    grasp_to_json,
    plan_grasp,
    reference_graspable,
    stage_move_to_json,
)
from recon.errors import InputError
from recon.types import Fibers3D
from workbench.synth.rig import random_rig

RIG = random_rig(np.random.default_rng(21))
N_FROM_STAGE = np.linalg.inv(RIG.stage_from_frame["N"])


def _in_n(fibers):
    return moved(fibers, N_FROM_STAGE, "N")


def _turned_truth(points_n, alpha, shift_n=None):
    """Where the stage really carries frame-N points: a turn about the stage's own z axis."""
    shift_n = np.zeros(3) if shift_n is None else shift_n
    shift_stage = RIG.to_stage("N", shift_n[None]) - RIG.to_stage("N", np.zeros((1, 3)))
    stage = RIG.to_stage("N", points_n) + shift_stage
    return RIG.to_frame("N", stage @ rotation_z(alpha).T)


def test_plan_predicts_the_turn_and_targets_match_the_rigid_transforms():
    calib = RIG.calibration()
    rng = np.random.default_rng(8)
    planned = 0
    for _ in range(100):
        if planned == 5:
            break
        result = plan_grasp(_in_n(random_fibers(rng)), GraspParams(), calib)
        if not result.graspable:
            continue
        planned += 1
        assert result.primary is not None and result.secondary is not None
        assert result.primary_after is not None and result.alpha_rad is not None
        points = np.vstack([result.primary, result.secondary])
        after = _turned_truth(points, result.alpha_rad, result.centring_shift_um)
        np.testing.assert_allclose(result.primary_after, after[:2], atol=1e-6)
        np.testing.assert_allclose(result.secondary_after, after[2], atol=1e-6)
        # Aligned: primaries on a line parallel to N's y, north's first, secondary to the west.
        d = result.primary_after[0] - result.primary_after[1]
        assert d[1] > 0
        assert abs(np.degrees(np.arctan2(d[0], d[1]))) < 0.05
        assert result.secondary_after[0] < result.primary_after[:, 0].min()
        stage_after = RIG.to_stage("N", after)
        for frame, index in (("N", 0), ("S", 1), ("W", 2)):
            jaw = RIG.to_frame(frame, stage_after[index : index + 1])[0]
            target = result.targets[frame] + RIG.tool_offsets_um[frame]
            assert np.linalg.norm(target - jaw) < 1.0
            np.testing.assert_allclose(target, jaw, atol=1e-6)
    assert planned == 5


def test_a_bond_the_turn_would_carry_out_of_view_is_centred_first():
    calib = RIG.calibration()
    fibers = _in_n(
        crossing_fibers(
            centre_um=(1800.0, 1000.0, 0.0),
            angle_a_rad=np.deg2rad(70.0),
            angle_b_rad=np.deg2rad(160.0),
            extent_a_um=(900.0, 900.0),
            extent_b_um=(700.0, 700.0),
        )
    )
    result = plan_grasp(fibers, GraspParams(), calib)
    assert result.alpha_rad is not None and result.centring_shift_um is not None
    assert calib.stage is not None
    axis, up = calib.stage.point_um, calib.stage.direction
    bond = np.vstack([fibers.fiber_a_um, fibers.fiber_b_um])
    cameras = calib.camera_pair("N")
    margin = 25.0 / calib.pixel_size_um()
    assert in_view(cameras, calib.image_size, bond, margin_px=margin)
    assert not in_view(
        cameras, calib.image_size, turn_points(bond, result.alpha_rad, axis, up), margin_px=margin
    )
    shift = result.centring_shift_um
    assert np.linalg.norm(shift) > 1000.0
    assert shift[2] == 0.0  # the xy stage moves in frame N's xy plane
    turned = turn_points(bond + shift, result.alpha_rad, axis, up)
    assert in_view(cameras, calib.image_size, turned, margin_px=margin)
    after = _turned_truth(np.vstack([result.primary, result.secondary]), result.alpha_rad, shift)
    np.testing.assert_allclose(result.primary_after, after[:2], atol=1e-6)
    np.testing.assert_allclose(result.secondary_after, after[2], atol=1e-6)


def test_a_reconstruction_in_another_frame_gives_the_same_plan():
    calib = RIG.calibration()
    # Curved, so that no two combinations tie (a tie may break differently in another frame).
    stage_bond = crossing_fibers(
        angle_a_rad=0.4,
        angle_b_rad=2.0,
        extent_a_um=(1200.0, 900.0),
        curvature_a_per_um=1e-4,
        curvature_b_per_um=2e-4,
    )
    in_n = plan_grasp(_in_n(stage_bond), GraspParams(), calib)
    s_from_stage = np.linalg.inv(RIG.stage_from_frame["S"])
    in_s = plan_grasp(moved(stage_bond, s_from_stage, "S"), GraspParams(), calib)
    assert in_n.graspable and in_s.graspable and in_s.frame == "S"
    assert in_s.alpha_rad == pytest.approx(in_n.alpha_rad, abs=1e-9)
    assert in_s.summed_distance_um == pytest.approx(in_n.summed_distance_um, abs=1e-6)
    for frame in ("N", "S", "W"):
        np.testing.assert_allclose(in_s.targets[frame], in_n.targets[frame], atol=1e-5)


def test_without_calibration_there_is_no_turn_prediction_and_no_target():
    result = plan_grasp(crossing_fibers(), GraspParams(), None)
    assert result.graspable and result.alpha_rad is not None
    assert result.primary_after is None and result.centring_shift_um is None
    assert result.targets == {}
    with pytest.raises(InputError, match="frame N"):
        plan_grasp(crossing_fibers(frame="S"), GraspParams(), None)


def test_json_of_a_plan_and_of_an_ungraspable_bond():
    calib = RIG.calibration()
    result = plan_grasp(_in_n(crossing_fibers()), GraspParams(), calib)
    doc = grasp_to_json(result)
    assert doc is not None
    assert set(doc) == {
        "primary_fiber",
        "primary",
        "secondary",
        "beta_deg",
        "summed_distance_um",
        "slack",
        "after_turn",
        "targets",
    }
    assert np.shape(doc["primary"]) == (2, 3) and set(doc["targets"]) == {"N", "S", "W"}
    assert set(doc["after_turn"]) == {"primary", "secondary", "bond_point"}
    np.testing.assert_allclose(doc["after_turn"]["primary"], result.primary_after)
    move = stage_move_to_json(result)
    assert move is not None and list(move) == ["xy_shift_um", "alpha_rad"]
    assert move["alpha_rad"] == result.alpha_rad and len(move["xy_shift_um"]) == 2
    short = plan_grasp(
        _in_n(crossing_fibers(extent_a_um=(400.0, 400.0), extent_b_um=(400.0, 400.0))),
        GraspParams(),
        calib,
    )
    assert not short.graspable and short.reason == "no-primary-points"
    assert short.primary is None and short.targets == {} and short.alpha_rad is None
    assert grasp_to_json(short) is None and stage_move_to_json(short) is None


def test_reference_graspable_answers_truth_from_centrelines():
    long = crossing_fibers()
    assert reference_graspable(long.fiber_a_um, long.fiber_b_um, long.bond_point_um)
    short = crossing_fibers(extent_a_um=(599.0, 599.0), extent_b_um=(599.0, 599.0))
    assert not reference_graspable(short.fiber_a_um, short.fiber_b_um, short.bond_point_um)


def test_the_reference_does_not_lean_on_the_pruned_search_it_checks(monkeypatch):
    # A fault in the pruned search (here: it never finds a combination) must show up as a
    # disagreement between plan and truth, not be copied into the truth.
    long = crossing_fibers()
    monkeypatch.setattr("grasp.search._best_pruned", lambda *args: None)
    assert plan_grasp(long, GraspParams(), None).reason == "no-straight-combination"
    assert reference_graspable(long.fiber_a_um, long.fiber_b_um, long.bond_point_um)


@settings(max_examples=15, deadline=None, derandomize=True)
@given(
    seed=st.integers(0, 2**32 - 1),
    turn_rad=st.floats(-np.pi, np.pi),
    shift_x=st.floats(-3000, 3000),
    shift_y=st.floats(-3000, 3000),
)
def test_moving_the_bond_in_xy_moves_the_plan_with_it(seed, turn_rad, shift_x, shift_y):
    fibers = random_fibers(np.random.default_rng(seed))
    transform = np.eye(4)
    transform[:3, :3] = rotation_z(turn_rad)
    transform[:3, 3] = [shift_x, shift_y, 0.0]
    base = plan_grasp(fibers, GraspParams(), None, spacing_um=2.0)
    other = plan_grasp(moved(fibers, transform, "N"), GraspParams(), None, spacing_um=2.0)
    assert other.graspable == base.graspable and other.reason == base.reason
    if not base.graspable:
        return
    assert base.primary is not None and other.primary is not None
    assert base.alpha_rad is not None and other.alpha_rad is not None
    expected = np.vstack([base.primary, base.secondary]) @ transform[:3, :3].T + transform[:3, 3]
    np.testing.assert_allclose(np.vstack([other.primary, other.secondary]), expected, atol=1e-6)
    assert other.primary_fiber == base.primary_fiber
    assert other.summed_distance_um == pytest.approx(base.summed_distance_um, abs=1e-6)
    np.testing.assert_allclose(other.beta_deg, base.beta_deg, atol=1e-6)
    # The bond turned by φ needs φ less of a stage turn.
    change = np.mod(other.alpha_rad - (base.alpha_rad - turn_rad) + np.pi, 2 * np.pi) - np.pi
    assert abs(change) < 1e-9


def test_slack_of_a_hand_built_bond_is_the_hand_computed_one():
    """A straight along x (-1000 to 800 µm), B straight at 80 degrees, 10 µm above A.

    B reaches only 560 µm past the crossing, so it has no primary beyond it (Condition 4) and
    A is primary. A vertex x on A is sqrt((x sin 80)^2 + 10^2) from B: Condition 3 first holds
    at |x| = 508 (the search's vertices are 1 µm apart), and likewise on B at t = -508.
    """
    theta = np.deg2rad(80.0)
    a = np.c_[np.linspace(-1000.0, 800.0, 361), np.zeros(361), np.zeros(361)]
    # 1559.9999 µm long: rounding cannot add a vertex to the search's 1 µm resampling.
    t = np.r_[np.linspace(-1000.0, 555.0, 312), 559.9999]
    b = np.c_[t * np.cos(theta), t * np.sin(theta), np.full_like(t, 10.0)]
    bond = np.array([0.0, 0.0, 5.0])
    result = plan_grasp(Fibers3D("N", a, b, bond), GraspParams(), None)
    assert result.graspable and result.primary_fiber == "A" and result.slack is not None
    np.testing.assert_allclose(np.sort(result.primary[:, 0]), [-508.0, 508.0], atol=1e-9)
    to_bond = np.hypot(508.0, 5.0)
    expected = {
        "condition_2_um": to_bond - 350.0,  # the secondary, 508 µm along B from the crossing
        "condition_3_um": np.hypot(508.0 * np.sin(theta), 10.0) - 500.0,
        "condition_4_um": (800.0 - 508.0) - 100.0,  # the primary nearer A's short end
        "condition_5_deg": 30.0 - (90.0 - 80.0),  # the secondary's section is 80 degrees off
    }
    assert result.slack.keys() == expected.keys()
    for key, value in expected.items():
        assert result.slack[key] == pytest.approx(value, abs=1e-3), key
    doc = grasp_to_json(result)
    assert doc is not None and doc["slack"] == result.slack


def _on_the_edge(sigma_um: float | None = None) -> Fibers3D:
    """A (x from -600 to 600 µm) under B (along y, 10 µm up): A's only admissible vertices, at
    x = ±500 (Condition 3 needs |x| >= 499.9), are exactly d_e = 100 µm from its ends."""
    a = np.c_[np.linspace(-600.0, 600.0, 241), np.zeros(241), np.zeros(241)]
    b = np.c_[np.zeros(401), np.linspace(-1000.0, 1000.0, 401), np.full(401, 10.0)]
    if sigma_um is None:
        return Fibers3D("N", a, b, np.array([0.0, 0.0, 5.0]))
    return Fibers3D("N", a, b, np.array([0.0, 0.0, 5.0]), np.full(len(a), sigma_um),
                    np.full(len(b), sigma_um), sigma_um)  # fmt: skip


def test_a_plan_on_a_conditions_edge_is_refused_with_a_margin_and_accepted_without():
    literal = plan_grasp(_on_the_edge(), GraspParams(margin="fixed", margin_um=0.0), None)
    assert literal.graspable and literal.slack is not None
    assert literal.slack["condition_4_um"] == pytest.approx(0.0, abs=1e-9)
    fixed = plan_grasp(_on_the_edge(), GraspParams(margin="fixed", margin_um=0.5), None)
    assert not fixed.graspable and fixed.reason == "no-secondary-point"  # B primary: A has none
    # "auto" tightens by k sigma of the reconstruction, and by nothing on fibres without one.
    assert plan_grasp(_on_the_edge(), GraspParams(), None).graspable
    auto = plan_grasp(_on_the_edge(sigma_um=2.0), GraspParams(margin_k=1.0), None)
    assert not auto.graspable and auto.reason == "no-secondary-point"
    assert plan_grasp(_on_the_edge(sigma_um=2.0), GraspParams(margin_k=0.0), None).graspable
    # The truth's answer stays literal whatever the margin asked for.
    edge = _on_the_edge()
    strict = GraspParams(margin="fixed", margin_um=50.0)
    assert reference_graspable(edge.fiber_a_um, edge.fiber_b_um, edge.bond_point_um, strict)


def test_rig_planning_keeps_eq_9_in_the_result_and_its_sections_give_the_aligned_turn():
    # A along x, B at 66 degrees to it (β_s = 24), both straight: the same grasp either way,
    # and result.json's turn stays Eq. (9)'s; the sections, measured in frame N from the
    # plan's points in frame S, give the turn leaving every section 12 degrees off its jaws.
    calib = RIG.calibration()
    cross = crossing_fibers(angle_b_rad=np.deg2rad(66.0), extent_a_um=(1500.0, 1500.0),
                            extent_b_um=(1500.0, 1500.0))  # fmt: skip
    in_n = _in_n(cross)
    in_s = moved(in_n, np.linalg.inv(RIG.stage_from_frame["S"]) @ RIG.stage_from_frame["N"], "S")
    paper = plan_grasp(in_s, GraspParams(), calib)
    rig = plan_grasp(in_s, GraspParams(turn="aligned", jaw_tolerance_deg=13.0), calib)
    assert paper.graspable and rig.graspable
    assert rig.alpha_rad == pytest.approx(paper.alpha_rad)
    assert stage_move_to_json(rig) == stage_move_to_json(paper)
    assert plan_grasp(in_s, GraspParams(turn="aligned", jaw_tolerance_deg=11.0), calib).reason == (
        "no-straight-combination"
    )
    assert rig.primary_fiber is not None and rig.primary is not None and rig.secondary is not None
    fibers = {"A": in_s.fiber_a_um, "B": in_s.fiber_b_um}
    sections = grasp_sections_rad(fibers, rig.primary_fiber, rig.primary, rig.secondary,
                                  200.0, calib, "S")  # fmt: skip
    alpha = float(rig.alpha_rad)
    np.testing.assert_allclose(np.rad2deg(jaw_misalign_rad(sections, alpha)), [0, 0, 24], atol=0.2)
    turn = aligned_turn_rad(alpha, sections)
    assert abs(np.rad2deg(turn - alpha)) == pytest.approx(12.0, abs=0.2)
    np.testing.assert_allclose(np.rad2deg(jaw_misalign_rad(sections, turn)), [12] * 3, atol=0.2)
