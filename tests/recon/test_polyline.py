"""Polylines: arc length, resampling and closest approach, on hand-checkable shapes."""

import numpy as np
import pytest

from grasp._testdata import crossing_fibers
from recon.polyline import (
    arc_length_um,
    closest_approach,
    local_linear,
    local_linear_support,
    local_linear_support_reference,
    local_quadratic_support,
    local_quadratic_support_reference,
    match_to_truth,
    polyline_distance_um,
    project_arc_length_um,
    resample,
    symmetric_mean_distance_um,
    window_indices,
)


def _arc(radius_um: float, count: int) -> np.ndarray:
    t = np.linspace(0, np.pi / 2, count)
    return np.c_[radius_um * np.cos(t), radius_um * np.sin(t), np.zeros(count)]


def test_arc_length_of_a_right_angle():
    corner = np.array([[0.0, 0, 0], [3, 0, 0], [3, 4, 0]])
    np.testing.assert_allclose(arc_length_um(corner), [0, 3, 7])


def test_resample_keeps_ends_and_spacing_and_stays_on_the_polyline():
    arc = _arc(1000.0, 40)
    out = resample(arc, 2.0)
    np.testing.assert_allclose(out[[0, -1]], arc[[0, -1]])
    steps = np.linalg.norm(np.diff(out, axis=0), axis=1)
    assert steps.max() <= 2.0 + 1e-9
    # Resampled vertices lie on the input polyline, in order: about its length (corners at input
    # vertices are cut), and within the chord sag of the true circle.
    assert arc_length_um(out)[-1] == pytest.approx(arc_length_um(arc)[-1], rel=1e-4)
    radius = np.linalg.norm(out[:, :2], axis=1)
    chord_sag = 1000.0 * (1 - np.cos(np.pi / 2 / 39 / 2))
    assert radius.max() <= 1000.0 + 1e-9 and radius.min() >= 1000.0 - chord_sag - 1e-9


def test_closest_approach_of_two_skew_lines_is_exact_between_vertices():
    # Vertices 5 µm apart, the true closest points (30, 0, 0) and (30, 0, 12) lie between them.
    t = np.linspace(-102.5, 97.5, 41)
    a = np.c_[t, np.zeros_like(t), np.zeros_like(t)]
    b = np.c_[np.full_like(t, 30.0), t, np.full_like(t, 12.0)]
    point, dist = closest_approach(a, b)
    np.testing.assert_allclose(point, [30, 0, 6], atol=1e-9)
    assert dist == pytest.approx(12.0, abs=1e-9)


def test_exact_polyline_distance_and_projection():
    polyline = np.array([[0.0, 0, 0], [100, 0, 0], [100, 100, 0]])
    points = np.array([[50.0, 30, 0], [130, 50, 40], [-30, -40, 0]])
    np.testing.assert_allclose(polyline_distance_um(points, polyline), [30, 50, 50])
    np.testing.assert_allclose(project_arc_length_um(points, polyline), [50, 150, 0])


def test_symmetric_mean_distance_of_parallel_lines():
    line = np.c_[np.linspace(0, 1000, 101), np.zeros(101), np.zeros(101)]
    assert symmetric_mean_distance_um(line, line + np.array([0, 3.0, 4.0])) == pytest.approx(
        5.0, abs=1e-6
    )
    # A reconstruction that stops 100 µm short: one side sees 0, the other a ramp of 0..100.
    short = line[line[:, 0] <= 900]
    expected = 0.5 * (0.0 + np.mean(np.clip(np.arange(0, 1000.5, 0.5) - 900, 0, None)))
    assert symmetric_mean_distance_um(short, line) == pytest.approx(expected, rel=1e-3)


def test_fibres_are_matched_by_shape_not_by_name():
    truth = crossing_fibers(curvature_a_per_um=1e-4, curvature_b_per_um=-2e-4)
    true = {"A": truth.fiber_a_um, "B": truth.fiber_b_um}
    rng = np.random.default_rng(0)
    jitter = {n: f + rng.normal(0, 2.0, f.shape) for n, f in true.items()}
    match = match_to_truth(jitter, true)
    assert match.names == {"A": "A", "B": "B"}
    assert 1.0 < match.distance_um["A"] < 3.0 and 1.0 < match.distance_um["B"] < 3.0
    assert match_to_truth({"A": jitter["B"], "B": jitter["A"]}, true).names == {"A": "B", "B": "A"}


def _exact_naming(reconstructed: dict, true: dict) -> dict[str, str]:
    d = {(r, t): symmetric_mean_distance_um(reconstructed[r], true[t]) for r in "AB" for t in "AB"}
    straight = d["A", "A"] + d["B", "B"] <= d["A", "B"] + d["B", "A"]
    return {"A": "A", "B": "B"} if straight else {"A": "B", "B": "A"}


@pytest.mark.parametrize("seed", range(12))
def test_naming_with_its_lower_bound_equals_the_exact_rule(seed):
    # Random wiggly fibres, some far apart, some nearly on top of each other (near ties).
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, 60)[:, None]

    def wiggly() -> np.ndarray:
        ends = rng.uniform(0, 800, (2, 3))
        return ends[0] + t * (ends[1] - ends[0]) + rng.normal(0, 15, (1, 3)) * np.sin(6 * t)

    true = {"A": wiggly(), "B": wiggly()}
    mix = rng.uniform(0.3, 0.7) if seed % 3 == 0 else float(seed % 2)
    reconstructed = {
        "A": (1 - mix) * true["A"] + mix * true["B"] + rng.normal(0, 2, true["A"].shape),
        "B": mix * true["A"] + (1 - mix) * true["B"] + rng.normal(0, 2, true["B"].shape),
    }
    match = match_to_truth(reconstructed, true)
    assert match.names == _exact_naming(reconstructed, true)
    for r, name in match.names.items():
        assert match.distance_um[r] == symmetric_mean_distance_um(reconstructed[r], true[name])


def _fit_inputs(seed):
    """Positions (some repeated), three value columns and weights (a tenth zero) to fit."""
    rng = np.random.default_rng(seed)
    s_in = np.sort(rng.uniform(0, 300, 700))
    s_in[100:140] = s_in[100]  # repeated positions
    values = np.c_[np.sin(s_in / 20), s_in**1.5 / 100, rng.normal(0, 1, s_in.size)]
    weights = rng.uniform(0, 4, s_in.size) * (rng.random(s_in.size) > 0.1)
    return s_in, values, weights


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_compiled_local_linear_fit_equals_the_numpy_sums(seed):
    s_in, values, weights = _fit_inputs(seed)
    # Outputs inside, beyond both ends (one-sided windows: the mean) and in an empty stretch.
    s_out = np.r_[np.linspace(-40, 340, 500), 1e4]
    for w in (None, weights):
        for sigma in (0.7, 6.0, 35.0):
            got = local_linear_support(s_in, values, s_out, sigma, weights=w)
            want = local_linear_support_reference(s_in, values, s_out, sigma, weights=w)
            np.testing.assert_allclose(got[1], want[1], rtol=1e-12, atol=1e-300)
            np.testing.assert_allclose(got[0], want[0], rtol=1e-9, atol=1e-9)
    assert local_linear(s_in, values, s_in, 6.0).shape == values.shape


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_compiled_local_quadratic_fit_equals_the_numpy_reference(seed):
    s_in, values, weights = _fit_inputs(seed)
    weights[300:420] = 0.0  # a gap to bridge
    weights[520:560] = 0.0
    weights[540] = 1.0  # one weighted point in a gap: no parabola there, the line
    # Outputs inside, in the gaps, beyond both ends (one-sided windows) and far off.
    s_out = np.r_[np.linspace(-40, 340, 500), s_in[300:420:7], 1e4]
    n_linear = 0
    for sigma in (0.7, 6.0, 35.0):
        got = local_quadratic_support(s_in, values, s_out, sigma, weights)
        want = local_quadratic_support_reference(s_in, values, s_out, sigma, weights)
        np.testing.assert_allclose(got[1], want[1], rtol=1e-12, atol=1e-300)
        # The two sum in different orders, so they differ by rounding times the condition of
        # the window's moment matrix: 1e-9 where it is below 1e6 (every window with points on
        # both sides), relatively 1e-3 on the one-sided windows near the ends (up to 1e9).
        idx, valid = window_indices(s_in, s_out, 4 * sigma)
        ds = (s_in[idx] - s_out[:, None]) / sigma
        w = np.exp(-0.5 * ds**2) * valid * weights[idx]
        m = np.stack([(w * ds**k).sum(1) for k in range(5)], 1)
        cond = np.linalg.cond(m[:, [[0, 1, 2], [1, 2, 3], [2, 3, 4]]] + 1e-300)
        good = cond < 1e6
        assert good.sum() > 200
        np.testing.assert_allclose(got[0][good], want[0][good], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(got[0][~good], want[0][~good], rtol=1e-3, atol=1e-9)
        linear, _ = local_linear_support(s_in, values, s_out, sigma, weights=weights)
        n_linear += int(np.sum(np.all(got[0] == linear, axis=1)))
    assert n_linear > 0  # the cases where the window cannot fix a parabola were reached


def test_local_quadratic_bridges_a_crest_the_local_line_flattens():
    # A drape 8 µm high (Gaussian, sigma 60 µm) with no samples over its middle 60 µm: a local
    # line through the flanks sits about curvature x sigma^2 / 2 low, a parabola follows them.
    s = np.arange(-400.0, 401.0, 2.5)
    height = 8.0 * np.exp(-0.5 * (s / 60.0) ** 2)
    weights = (np.abs(s) > 30.0).astype(float)
    at = np.array([0.0])
    for sigma, line_low, quad_within in ((20.0, 1.0, 0.4), (80.0, 4.0, 3.0)):
        line, support = local_linear_support(s, height[:, None], at, sigma, weights=weights)
        quad, quad_support = local_quadratic_support(s, height[:, None], at, sigma, weights)
        assert quad_support == pytest.approx(support)
        assert 8.0 - line[0, 0] > line_low
        assert abs(quad[0, 0] - 8.0) < quad_within
        assert quad[0, 0] > line[0, 0] + 1.0
    # Exact on a parabola, where the line is off by the curvature term.
    parabola = 5.0 - 0.001 * s**2
    quad, _ = local_quadratic_support(s, parabola[:, None], at, 40.0, weights)
    assert quad[0, 0] == pytest.approx(5.0, abs=1e-9)
