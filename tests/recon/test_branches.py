"""Legality and clockwise branch sorting (III.B, Eq. 5) on hand-made skeletons."""

import numpy as np
import pytest

from recon.analyse import analyse_image
from recon.branches import GAP_TOLERANCE_PX, crossing_gap_px, fibre_widths_px, sort_branches
from recon.params import PreprocessConfig
from recon.skeleton import skeleton_graph
from tests.recon._images import render, skeleton_from_polylines

SHAPE = (200, 200)


def _graph(lines):
    return skeleton_graph(skeleton_from_polylines(lines, SHAPE), spur_px=4)


def _ray(centre, angle_deg, length):
    a = np.deg2rad(angle_deg)
    return np.round(np.asarray(centre, float) + length * np.array([np.cos(a), np.sin(a)]))


def _near(points, target, tol=1.5):
    return np.linalg.norm(np.asarray(points, float) - np.asarray(target, float)) <= tol


def test_plus_sign_sorts_clockwise_on_screen_from_the_right():
    # Screen angles (v grows down): 10 deg points right and slightly down; 100 deg down;
    # 190 deg left; 280 deg up. Clockwise on screen from the right: 10, 100, 190, 280.
    c = np.array([100.0, 100.0])
    angles = [190, 10, 280, 100]  # drawn in a scrambled order
    tips = {a: _ray(c, a, 60 + a / 10) for a in angles}
    reason, bond = sort_branches(
        _graph([np.array([c, tips[a]]) for a in angles]), max_width_px=20, direction_px=20
    )
    assert reason is None and bond is not None
    assert len(bond.branches_px) == 4 and bond.branch_points_px.shape == (1, 2)
    np.testing.assert_array_equal(bond.crossing_px, c)
    for k, a in enumerate([10, 100, 190, 280]):
        branch = bond.branches_px[k]
        assert _near(branch[0], c) and _near(branch[-1], tips[a])  # crossing outwards
        assert _near(bond.end_points_px[k], tips[a])
    f, g = bond.fibers_px
    # F = B1 u B3 from B1's free end through the crossing to B3's; F' = B2 u B4.
    assert _near(f[0], tips[10]) and _near(f[-1], tips[190])
    assert _near(g[0], tips[100]) and _near(g[-1], tips[280])
    assert min(np.linalg.norm(f - c, axis=1)) < 1 and min(np.linalg.norm(g - c, axis=1)) < 1
    for fibre in (f, g):
        assert np.linalg.norm(np.diff(fibre, axis=0), axis=1).max() <= np.sqrt(2) + 1e-9


def _two_branch_point_x(gap: float, rise: float = 40.0):
    """A shallow X: two Y branch points ``gap`` px apart joined by a horizontal B5."""
    j1, j2 = np.array([90.0, 100.0]), np.array([90.0 + gap, 100.0])
    tips = {
        "upper_left": j1 + np.array([-60, -rise]),
        "lower_left": j1 + np.array([-60, rise]),
        "upper_right": j2 + np.array([60, -rise]),
        "lower_right": j2 + np.array([60, rise]),
    }
    lines = [
        np.array([j1, j2]),
        np.array([j1, tips["upper_left"]]),
        np.array([j1, tips["lower_left"]]),
        np.array([j2, tips["upper_right"]]),
        np.array([j2, tips["lower_right"]]),
    ]
    return _graph(lines), j1, j2, tips


def test_x_with_two_branch_points_has_b5_in_both_fibres():
    graph, j1, j2, tips = _two_branch_point_x(gap=16)
    reason, bond = sort_branches(graph, max_width_px=20, direction_px=15)
    assert reason is None and bond is not None
    # Clockwise on screen about the mean: lower right (~34 deg), lower left (~146 deg),
    # upper left (~214 deg), upper right (~326 deg).
    order = ["lower_right", "lower_left", "upper_left", "upper_right"]
    for k, name in enumerate(order):
        assert _near(bond.end_points_px[k], tips[name])
    assert len(bond.branches_px) == 5 and bond.branch_points_px.shape == (2, 2)
    np.testing.assert_allclose(bond.crossing_px, (j1 + j2) / 2, atol=1)
    # B1 (lower right) leaves j2, so B5 runs from j2 to j1.
    assert _near(bond.branch_points_px[0], j2) and _near(bond.branch_points_px[1], j1)
    b5 = bond.branches_px[4]
    assert _near(b5[0], j2) and _near(b5[-1], j1)
    f, g = bond.fibers_px
    # F = B1 u B5 u B3: lower right -> j2 -> j1 -> upper left; F' = lower left -> upper right.
    assert _near(f[0], tips["lower_right"]) and _near(f[-1], tips["upper_left"])
    assert _near(g[0], tips["lower_left"]) and _near(g[-1], tips["upper_right"])
    for fibre in (f, g):
        assert any(_near(p, j1) for p in fibre) and any(_near(p, j2) for p in fibre)
        assert np.linalg.norm(np.diff(fibre, axis=0), axis=1).max() <= np.sqrt(2) + 1e-9
    length = sum(np.linalg.norm(np.diff(f, axis=0), axis=1))
    assert length > 2 * np.hypot(60, 40) + 16 - 2


def test_branch_points_further_apart_than_w_are_illegal():
    graph, *_ = _two_branch_point_x(gap=30)
    assert sort_branches(graph, max_width_px=20, direction_px=15) == ("branch-points", None)
    assert sort_branches(graph, max_width_px=31, direction_px=15)[0] is None


def test_angle_rule_allows_branch_points_w_over_sin_theta_apart():
    # Arms at +-atan(20/60) = 18.4 deg from the horizontal: F and F' cross at 36.9 deg, so
    # the angle rule allows W / sin(36.9 deg) = 20 / 0.6 = 33.3 px between branch points.
    for gap, legal in ((26, True), (40, False)):
        graph, *_ = _two_branch_point_x(gap=gap, rise=20)
        paper = sort_branches(graph, max_width_px=20, direction_px=15)
        angle = sort_branches(graph, max_width_px=20, direction_px=15, gap_rule="angle")
        assert paper == ("branch-points", None)
        assert (angle[0] is None) == legal


def test_t_junction_has_three_end_points():
    c = np.array([100.0, 100.0])
    lines = [
        np.array([c - np.array([70, 0]), c + np.array([70, 0])]),
        np.array([c, c + np.array([0, 60])]),
    ]
    assert sort_branches(_graph(lines), max_width_px=20, direction_px=15) == ("end-points", None)


def test_h_shape_has_four_ends_but_distant_branch_points():
    lines = [
        np.array([[40.0, 40.0], [40.0, 160.0]]),
        np.array([[160.0, 40.0], [160.0, 160.0]]),
        np.array([[40.0, 100.0], [160.0, 100.0]]),
    ]
    graph = _graph(lines)
    assert len(graph.end_nodes) == 4 and len(graph.branch_nodes) == 2
    assert sort_branches(graph, max_width_px=20, direction_px=15) == ("branch-points", None)


def test_a_line_has_no_branch_point():
    graph = _graph([np.array([[20.0, 20.0], [180.0, 150.0]])])
    assert sort_branches(graph, max_width_px=20, direction_px=15) == ("end-points", None)


def test_three_close_branch_points_merge_into_one_crossing():
    # Two fibres crossing at a small cycle (a hole the clean-up did not fill): four branch
    # points within W become one crossing at their mean, F and F' still run end to end.
    c = np.array([100.0, 100.0])
    square = np.array(
        [
            c + np.array([-4, -4]),
            c + np.array([4, -4]),
            c + np.array([4, 4]),
            c + np.array([-4, 4]),
            c + np.array([-4, -4]),
        ]
    )
    lines = [
        square,
        np.array([c + np.array([-4, -4]), c + np.array([-60, -60])]),
        np.array([c + np.array([4, -4]), c + np.array([60, -60])]),
        np.array([c + np.array([4, 4]), c + np.array([60, 60])]),
        np.array([c + np.array([-4, 4]), c + np.array([-60, 60])]),
    ]
    graph = _graph(lines)
    assert len(graph.branch_nodes) == 4
    reason, bond = sort_branches(graph, max_width_px=20, direction_px=15)
    assert reason is None and bond is not None
    assert bond.branch_points_px.shape == (1, 2) and len(bond.branches_px) == 4
    np.testing.assert_allclose(bond.crossing_px, c, atol=1)
    f, g = bond.fibers_px
    assert _near(f[0], c + np.array([60, 60])) and _near(f[-1], c + np.array([-60, -60]))
    assert _near(g[0], c + np.array([-60, 60])) and _near(g[-1], c + np.array([60, -60]))
    for fibre in (f, g):
        assert np.linalg.norm(np.diff(fibre, axis=0), axis=1).max() <= np.sqrt(2) + 1e-9


PIXEL_UM = 2.45
WIDE_PX, NARROW_PX = 14.0, 10.0  # 34 and 24.5 µm


def _line(centre, angle_deg: float, back: float, forward: float) -> np.ndarray:
    d = np.array([np.cos(np.deg2rad(angle_deg)), np.sin(np.deg2rad(angle_deg))])
    return np.linspace(centre - back * d, centre + forward * d, 200)


def _crossing(angle_deg: float, seed: int, *, t_junction: bool = False) -> np.ndarray:
    """Fibres 14 and 10 px wide crossing at ``angle_deg``; with ``t_junction`` the second starts
    on the first instead of crossing it."""
    centre = np.array([350.0, 250.0])
    second = _line(centre, angle_deg, 0.0 if t_junction else 300.0, 300.0)
    rng = np.random.default_rng(seed)
    return render([_line(centre, 0.0, 300.0, 300.0), second], [WIDE_PX, NARROW_PX], rng,
                  shape=(500, 700), n_specks=0)  # fmt: skip


def _feet_px(w1: float, w2: float, angle_deg: float) -> tuple[float, float]:
    """Feet of the overlap's acute corners on each centreline, built from the edge lines.

    Independent of the closed form: intersect the ribbons' edge lines, take the two corners
    where the acute wedges end, and project their difference onto each fibre's direction.
    """
    t = np.deg2rad(angle_deg)
    d1, d2 = np.array([1.0, 0.0]), np.array([np.cos(t), np.sin(t)])
    n1, n2 = np.array([0.0, 1.0]), np.array([-np.sin(t), np.cos(t)])

    def corner(s1: float, s2: float) -> np.ndarray:
        return np.linalg.solve(np.array([n1, n2]), [s1 * w1 / 2, s2 * w2 / 2])

    corners = [corner(s1, s2) for s1 in (-1, 1) for s2 in (-1, 1)]
    # The acute wedge between arms d1 and d2 ends at the corner furthest along d1 + d2.
    acute = max(corners, key=lambda c: c @ (d1 + d2))
    other = min(corners, key=lambda c: c @ (d1 + d2))
    diagonal = acute - other
    return abs(diagonal @ d1), abs(diagonal @ d2)


def test_crossing_gap_is_the_feet_of_the_acute_corners_plus_the_fill():
    for w1, w2, angle in ((14.0, 10.0, 25.0), (10.0, 10.0, 60.0), (8.0, 16.0, 38.0)):
        expected = max(_feet_px(w1, w2, angle))
        theta = np.deg2rad(angle)
        assert crossing_gap_px(w1, w2, theta) == pytest.approx(expected, rel=1e-9)
        assert crossing_gap_px(w1, w2, np.pi - theta) == pytest.approx(expected, rel=1e-9)
        # A wedge closed to half-width r moves each corner r / sin(theta/2) out along the
        # bisector: each foot r cot(theta/2) further out.
        filled = crossing_gap_px(w1, w2, theta, corner_fill_px=2.0)
        assert filled - expected == pytest.approx(4.0 / np.tan(theta / 2), rel=1e-9)
    # Perpendicular: the feet are the wider fibre's width apart; below 15 degrees it stops growing.
    assert crossing_gap_px(10.0, 6.0, np.pi / 2) == pytest.approx(10.0)
    assert crossing_gap_px(10.0, 6.0, np.deg2rad(5)) == crossing_gap_px(10.0, 6.0, np.deg2rad(15))


@pytest.mark.parametrize("angle_deg", [20.0, 25.0, 30.0, 40.0])
def test_thinned_branch_points_sit_near_the_feet_within_the_bound(angle_deg):
    analysis = analyse_image(_crossing(angle_deg, 0), PreprocessConfig(), pixel_size_um=PIXEL_UM)
    assert analysis.reason is None and analysis.bond is not None
    gap = float(np.linalg.norm(np.diff(analysis.bond.branch_points_px, axis=0)))
    # The mask's widths (the threshold keeps the dimmer stroke narrower than drawn).
    widths = fibre_widths_px(analysis.binary, list(analysis.bond.branches_px[:4]), 20.0)
    assert 6.0 < min(widths) <= max(widths) < WIDE_PX + 2
    feet = max(_feet_px(*widths, angle_deg))
    fill_px = PreprocessConfig().corner_fill_um / PIXEL_UM
    bound = crossing_gap_px(*widths, np.deg2rad(angle_deg), corner_fill_px=fill_px)
    # Zhang-Suen branches near the feet (the medial axis's branch points are about half as
    # far apart), and within the bound.
    assert 0.8 * feet <= gap <= bound + GAP_TOLERANCE_PX


def test_a_25_degree_crossing_of_known_widths_is_legal_and_a_t_junction_is_not():
    literal = PreprocessConfig(gap_rule="paper")
    for seed in range(3):
        crossing = _crossing(25.0, seed)
        width = analyse_image(crossing, PreprocessConfig(), pixel_size_um=PIXEL_UM)
        assert width.reason is None and width.bond is not None
        assert len(width.bond.branch_points_px) == 2
        # Its branch points are further apart than the angle rule's cap of 2 W allows.
        gap = np.linalg.norm(np.diff(width.bond.branch_points_px, axis=0))
        assert gap > 2 * 50.0 / PIXEL_UM
        angle = analyse_image(crossing, PreprocessConfig(gap_rule="angle"), pixel_size_um=PIXEL_UM)
        assert angle.reason == "branch-points"
        # The paper's literal rule: branch points further apart than W are no bond ...
        assert analyse_image(crossing, literal, pixel_size_um=PIXEL_UM).reason == "branch-points"
        # ... and the same skeleton is one once W exceeds their distance.
        wide_w = PreprocessConfig(gap_rule="paper", W_um=(gap + 1) * PIXEL_UM)
        assert analyse_image(crossing, wide_w, pixel_size_um=PIXEL_UM).reason is None
        tee = _crossing(25.0, seed, t_junction=True)
        for config in (PreprocessConfig(), literal):
            assert analyse_image(tee, config, pixel_size_um=PIXEL_UM).reason == "end-points"


def test_two_shallow_junctions_far_apart_stay_illegal_under_the_width_rule():
    # Fibres B and C end on A at 25 degrees, 150 px apart on opposite sides: four ends and two
    # branch points, like a shallow X, but twice as far apart as one crossing's feet can be.
    centre = np.array([350.0, 250.0])
    a = _line(centre, 0.0, 300.0, 300.0)
    b = _line(centre - np.array([75.0, 0.0]), 205.0, 0.0, 250.0)
    c = _line(centre + np.array([75.0, 0.0]), 25.0, 0.0, 250.0)
    image = render([a, b, c], [WIDE_PX, NARROW_PX, NARROW_PX], np.random.default_rng(4),
                   shape=(500, 700), n_specks=0)  # fmt: skip
    analysis = analyse_image(image, PreprocessConfig(), pixel_size_um=PIXEL_UM)
    assert analysis.graph is not None and len(analysis.graph.end_nodes) == 4
    assert analysis.reason == "branch-points"
    bound = crossing_gap_px(WIDE_PX, NARROW_PX, np.deg2rad(25.0), corner_fill_px=5 / PIXEL_UM)
    assert 150.0 > 1.5 * (bound + GAP_TOLERANCE_PX)


def _kinked_crossing(run_deg: float, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A crosses B at 40 degrees; just past the crossing B kinks to run along A at ``run_deg``.

    Returns the image and the two fibres' drawn centrelines.
    """
    centre = np.array([400.0, 250.0])
    a = _line(centre, 0.0, 350.0, 250.0)
    inward = np.array([np.cos(np.deg2rad(-40.0)), np.sin(np.deg2rad(-40.0))])
    kink = centre - 8.0 * inward  # 8 px past the crossing, below A
    run = np.array([-np.cos(np.deg2rad(run_deg)), np.sin(np.deg2rad(run_deg))])
    b = np.vstack(
        [np.linspace(centre + 260.0 * inward, kink, 150), np.linspace(kink, kink + 300 * run, 200)]
    )
    image = render([a, b], [WIDE_PX, NARROW_PX], np.random.default_rng(seed),
                   shape=(500, 700), n_specks=0)  # fmt: skip
    return image, a, b


@pytest.mark.parametrize("run_deg", [4.0, 6.0])
def test_a_fibre_kinking_along_the_other_is_bounded_by_its_own_shallow_wedge(run_deg):
    # One crossing (four ends): its 40-degree wedge ends near the crossing, the wedge between
    # A and B's run ends where the run parts from A, far out; each corner is bounded by its own
    # wedge, not by one angle for both.
    fill_px = PreprocessConfig().corner_fill_um / PIXEL_UM
    for seed in range(2):
        image, a, b = _kinked_crossing(run_deg, seed)
        analysis = analyse_image(image, PreprocessConfig(), pixel_size_um=PIXEL_UM)
        assert analysis.reason is None and analysis.bond is not None
        gap = float(np.linalg.norm(np.diff(analysis.bond.branch_points_px, axis=0)))
        widths = fibre_widths_px(analysis.binary, list(analysis.bond.branches_px[:4]), 20.0)
        at_floor = crossing_gap_px(*widths, np.deg2rad(15.0), corner_fill_px=fill_px)
        if run_deg == 4.0:  # beyond one angle's bound at the rule's 15-degree floor
            assert gap > at_floor + GAP_TOLERANCE_PX
        # F and F' are A and B: each fibre's two ends at one drawn fibre's ends.
        for fibre in analysis.bond.fibers_px:
            tips = fibre[[0, -1]]
            drawn = min((a, b), key=lambda line: np.linalg.norm(line[0] - tips).min())
            for tip in drawn[[0, -1]]:
                assert np.linalg.norm(tips - tip, axis=1).min() < 15.0


def test_widths_come_from_the_mask():
    mask = np.zeros((100, 200), bool)
    mask[40:51, :] = True  # 11 px wide along u
    arm = np.c_[np.arange(100.0, 200.0), np.full(100, 45.0)]
    widths = fibre_widths_px(mask, [arm, arm, arm, arm], direction_px=10.0)
    assert widths == pytest.approx((11.0, 11.0), abs=0.01)
