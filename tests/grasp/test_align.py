"""Alignment: α0 and α of Eqs. (8)-(9), the aligned turn, the modelled stage turn, centring and
the view test."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from grasp.align import (
    aligned_turn_rad,
    alignment_angle_rad,
    alpha0_rad,
    centring_shift_um,
    in_view,
    jaw_misalign_rad,
    least_squares_turn_rad,
    rotation_z,
    turn_points,
)

ALONG_X = np.array([[-500.0, 0.0], [500.0, 0.0]])


def test_alpha0_turns_the_primary_line_onto_y():
    assert alpha0_rad(ALONG_X) == pytest.approx(-np.pi / 2)
    assert alpha0_rad(ALONG_X[::-1]) == pytest.approx(-np.pi / 2)
    assert alpha0_rad(np.array([[0.0, 0.0], [0.0, 700.0]])) == pytest.approx(0.0)
    assert alpha0_rad(np.array([[0.0, 0.0], [100.0, 100.0]])) == pytest.approx(np.pi / 4)


@pytest.mark.parametrize(
    ("primary", "secondary", "alpha"),
    [
        (ALONG_X, [0.0, -500.0], -np.pi / 2),  # already west after α0: α = α0
        (ALONG_X, [0.0, 500.0], np.pi / 2),  # east after α0 < 0: α = α0 + π
        ([[0.0, 0.0], [100.0, 100.0]], [100.0, -100.0], np.pi / 4 - np.pi),  # α0 >= 0: α0 - π
        ([[0.0, 0.0], [100.0, 100.0]], [-100.0, 100.0], np.pi / 4),
    ],
)
def test_eq_9_branches(primary, secondary, alpha):
    got = alignment_angle_rad(np.asarray(primary), np.asarray(secondary))
    assert got == pytest.approx(alpha)


@settings(max_examples=50, deadline=None, derandomize=True)
@given(points=st.lists(st.floats(-3000, 3000), min_size=6, max_size=6))
def test_after_the_turn_the_primaries_align_with_y_and_the_secondary_is_west(points):
    xy = np.reshape(points, (3, 2))
    if np.linalg.norm(xy[1] - xy[0]) < 10.0:
        return
    line = (xy[1] - xy[0]) / np.linalg.norm(xy[1] - xy[0])
    off = xy[2] - xy[0]
    if abs(line[0] * off[1] - line[1] * off[0]) < 1.0:  # secondary (nearly) on the line
        return
    alpha = alignment_angle_rad(xy[:2], xy[2])
    assert -np.pi <= alpha < np.pi
    turned = xy @ rotation_z(alpha)[:2, :2].T
    assert turned[0, 0] == pytest.approx(turned[1, 0], abs=1e-6)
    assert turned[2, 0] < turned[0, 0]


def test_turn_about_a_vertical_axis_is_a_planar_rotation_about_its_point():
    axis_point = np.array([100.0, 200.0, 0.0])
    got = turn_points(np.array([[110.0, 200.0, 5.0]]), np.pi / 2, axis_point, [0.0, 0.0, 2.0])
    np.testing.assert_allclose(got, [[100.0, 210.0, 5.0]], atol=1e-12)


def test_turn_about_a_tilted_axis_keeps_the_axis_and_distances_and_inverts():
    rng = np.random.default_rng(4)
    axis_point = np.array([4000.0, 3000.0, -20.0])
    axis_dir = np.array([0.01, -0.005, 1.0])
    points = rng.uniform(-2000, 2000, (50, 3)) + axis_point
    turned = turn_points(points, 0.7, axis_point, axis_dir)
    np.testing.assert_allclose(turn_points(turned, -0.7, axis_point, axis_dir), points, atol=1e-9)
    on_axis = axis_point + np.outer([0.0, 500.0], axis_dir)
    np.testing.assert_allclose(turn_points(on_axis, 0.7, axis_point, axis_dir), on_axis)
    d = np.linalg.norm(points[:, None] - points[None], axis=2)
    np.testing.assert_allclose(np.linalg.norm(turned[:, None] - turned[None], axis=2), d)


def test_centring_moves_the_bounding_box_centre_onto_the_axis_across_it():
    points = np.array([[1000.0, 0.0, 10.0], [3000.0, 400.0, 30.0]])
    axis_dir = np.array([0.0, 0.0, 1.0])
    shift = centring_shift_um(points, np.zeros(3), axis_dir)
    np.testing.assert_allclose(shift, [-2000.0, -200.0, 0.0])


def test_in_view_honours_the_margin():
    P = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, 0, 1.0]])  # u = x, v = y
    points = np.array([[5.0, 5.0, 0.0], [94.0, 45.0, 0.0]])
    assert in_view((P, P), (100, 50), points, margin_px=4.0)
    assert not in_view((P, P), (100, 50), points, margin_px=5.0)


def _deg(*angles):
    return np.deg2rad(np.array(angles, dtype=np.float64))


def test_the_aligned_turn_halves_a_secondary_crossing_20_degrees_off_perpendicular():
    # Primaries along y already (Eq. 9 turns by 0), the secondary 20 degrees off x: turning by
    # -10 degrees leaves every section 10 degrees off its jaws instead of one 20 off.
    sections = _deg(90.0, 90.0, 20.0)
    np.testing.assert_allclose(np.rad2deg(jaw_misalign_rad(sections, 0.0)), [0.0, 0.0, 20.0])
    turn = aligned_turn_rad(0.0, sections)
    assert np.rad2deg(turn) == pytest.approx(-10.0)
    np.testing.assert_allclose(np.rad2deg(jaw_misalign_rad(sections, turn)), [10.0, 10.0, 10.0])


def test_primary_sections_tilted_apart_leave_nothing_to_gain():
    # A C-shaped primary: its sections 10 degrees either side of y; no turn beats Eq. (9)'s.
    sections = _deg(80.0, 100.0, 0.0)
    assert aligned_turn_rad(0.0, sections) == pytest.approx(0.0, abs=1e-12)
    # The same bond turned by -0.2 rad, Eq. (9) in its half-turn branch: kept, not flipped.
    turned = _deg(80.0, 100.0, 0.0) + 0.2
    assert aligned_turn_rad(np.pi - 0.2, turned) == pytest.approx(np.pi - 0.2)
    # Eq. (9) 5 degrees off the best turn (it is the primaries' line, not their sections).
    assert aligned_turn_rad(np.pi - 0.2 + np.deg2rad(5), turned) == pytest.approx(np.pi - 0.2)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(
    alpha=st.floats(-np.pi, np.pi),
    sections=st.lists(st.floats(0.0, np.pi), min_size=3, max_size=3),
)
def test_no_turn_aligns_the_sections_better_and_the_correction_is_the_least(alpha, sections):
    sections = np.asarray(sections)
    turn = aligned_turn_rad(alpha, sections)
    worst = jaw_misalign_rad(sections, turn).max()
    grid = np.linspace(-np.pi / 2, np.pi / 2, 3601)
    every = np.array([jaw_misalign_rad(sections, alpha + t).max() for t in grid])
    assert worst <= every.min() + 1e-9
    assert abs(turn - alpha) <= np.pi / 2 + 1e-12
    # The best worst angle is half the shortest arc holding the three wanted directions.
    wanted = np.sort(np.mod(sections + np.array([0.0, 0.0, np.pi / 2]), np.pi))
    arc = np.pi - np.diff(np.r_[wanted, wanted[0] + np.pi]).max()
    assert worst == pytest.approx(arc / 2, abs=1e-9)


def test_the_least_squares_turn_takes_a_third_of_a_lone_oblique_secondary():
    # Primaries along y, the secondary 24 degrees off x: the mean signed angle is 8 degrees,
    # so turning by -8 leaves (8, 8, 16) degrees: 11.3 RMS against 12 for the aligned turn's
    # (12, 12, 12), and 13.9 for Eq. (9)'s (0, 0, 24).
    sections = _deg(90.0, 90.0, 24.0)
    turn = least_squares_turn_rad(0.0, sections)
    assert np.rad2deg(turn) == pytest.approx(-8.0)
    np.testing.assert_allclose(np.rad2deg(jaw_misalign_rad(sections, turn)), [8.0, 8.0, 16.0])
    rms = {
        name: np.sqrt(np.mean(np.rad2deg(jaw_misalign_rad(sections, t)) ** 2))
        for name, t in (("eq9", 0.0), ("aligned", aligned_turn_rad(0.0, sections)),
                        ("least-squares", turn))
    }  # fmt: skip
    assert rms == pytest.approx({"eq9": 13.856, "aligned": 12.0, "least-squares": 11.314}, abs=1e-3)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(
    alpha=st.floats(-np.pi, np.pi),
    beta=st.lists(st.floats(-40.0, 40.0), min_size=3, max_size=3),
)
def test_no_turn_gives_a_smaller_sum_of_squared_jaw_angles(alpha, beta):
    # Sections whose signed angles to their jaws after Eq. (9)'s turn are ``beta`` (within 45
    # degrees, as Condition 5 leaves them).
    sections = np.deg2rad(np.asarray(beta)) + np.array([np.pi / 2, np.pi / 2, 0.0]) - alpha
    turn = least_squares_turn_rad(alpha, sections)
    total = float(np.sum(jaw_misalign_rad(sections, turn) ** 2))
    grid = alpha + np.deg2rad(np.linspace(-45.0, 45.0, 1801))
    every = np.array([np.sum(jaw_misalign_rad(sections, t) ** 2) for t in grid])
    assert total <= every.min() + 1e-12
    assert np.rad2deg(turn - alpha) == pytest.approx(-np.mean(beta), abs=1e-9)
    assert abs(turn - alpha) <= np.deg2rad(max(abs(b) for b in beta)) + 1e-12
