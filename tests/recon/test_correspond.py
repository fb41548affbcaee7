"""Correspondence matchers (III.C): hand-checkable kernels, then exact stereo projections."""

import numpy as np
import pytest
from scipy.spatial import KDTree

from recon.camera import project, triangulate
from recon.correspond import epipolar, match_fiber
from recon.correspond.chain import monotone
from recon.correspond.curvature import extrema, k_curvature, pairs_from_anchors
from recon.correspond.epipolar import (
    epipolar_crossings,
    epipolar_crossings_dense,
    fundamental_matrix,
)
from recon.params import CorrespondConfig
from recon.polyline import local_linear, point_at, resample, smooth_resample
from tests.recon._scenes import make_scene
from workbench.synth.rig import random_rig


def test_k_curvature_of_a_circle_is_k_over_r():
    # Points 1 px of arc apart on a circle of radius R: each chord of k samples turns k/R.
    R, k = 200.0, 10
    t = np.arange(0, 600) / R
    circle = np.c_[R * np.cos(t), R * np.sin(t)]
    kap = k_curvature(circle, k)
    np.testing.assert_allclose(kap[k:-k], k / R, rtol=1e-9)
    # Counter-clockwise in maths axes is clockwise as displayed (rows grow down): positive.
    assert np.all(kap[k:-k] > 0)
    np.testing.assert_allclose(k_curvature(circle[::-1], k)[k:-k], -k / R, rtol=1e-9)


def test_extrema_drop_those_within_theta_of_the_last_kept():
    signal = np.array([0.0, 1.0, 0.0, 0.95, 0.9, 3.0, 0.0, -2.0, 0.0])
    idx, kind = extrema(signal, 0.5)
    # Peak 1 (1.0, the first, kept); trough 2 (0.0, 1.0 from it); peak 3 (0.95, 0.95 from
    # 0.0); trough 4 (0.9) is within 0.5 of 0.95 and goes; peak 5 (3.0) and trough 7 (-2.0).
    assert idx.tolist() == [1, 2, 3, 5, 7]
    assert kind.tolist() == [1, -1, 1, 1, -1]
    idx, _ = extrema(signal, 1.5)
    assert idx.tolist() == [1, 5, 7]  # 0.0, 0.95 and 0.9 all lie within 1.5 of the kept 1.0


def test_monotone_keeps_the_longest_increasing_chain():
    pairs = np.array([[0, 0], [1, 5], [2, 1], [3, 2], [3, 3], [4, 4]], dtype=float)
    np.testing.assert_array_equal(monotone(pairs), [[0, 0], [2, 1], [3, 2], [4, 4]])


def test_equal_sections_between_anchors():
    got = pairs_from_anchors(np.array([[0.0, 0.0], [4.0, 2.0], [5.0, 6.0]]))
    np.testing.assert_allclose(got[:5], [[0, 0], [1, 0.5], [2, 1], [3, 1.5], [4, 2]])
    np.testing.assert_allclose(got[5:], [[4.25, 3], [4.5, 4], [4.75, 5], [5, 6]])


def test_local_linear_keeps_lines_and_ends():
    s = np.linspace(0, 100, 101)
    line = np.c_[2 * s + 1, -s]
    np.testing.assert_allclose(local_linear(s, line, s, 5.0), line, atol=1e-9)
    curve = smooth_resample(np.c_[s, np.zeros_like(s)], 3.0)
    np.testing.assert_allclose(curve[[0, -1]], [[0, 0], [100, 0]], atol=1e-9)
    assert np.allclose(np.diff(curve[:, 0]), 1.0)


def test_fundamental_matrix_satisfies_the_epipolar_constraint():
    scene = make_scene(0, scale=0.5)
    P1, P2 = scene.calib.camera_pair("N")
    F = fundamental_matrix(P1, P2)
    rng = np.random.default_rng(0)
    points = np.c_[rng.uniform(-2000, 2000, (50, 2)), rng.uniform(0, 50, 50)]
    m1 = np.c_[project(P1, points), np.ones(50)]
    m2 = np.c_[project(P2, points), np.ones(50)]
    lines = m1 @ F.T
    dist = np.abs(np.sum(lines * m2, axis=1)) / np.hypot(lines[:, 0], lines[:, 1])
    assert dist.max() < 1e-6


def _raw_errors_um(scene, config):
    P1, P2 = scene.calib.camera_pair("N")
    pixel_um = scene.calib.pixel_size_um()
    errors = []
    for k, truth in enumerate((scene.fiber_a_um, scene.fiber_b_um)):
        corr = match_fiber(scene.bond1.fibers_px[k], scene.bond2.fibers_px[k], P1, P2, config,
                           pixel_size_um=pixel_um, t_c_px=scene.calib.t_c_px)  # fmt: skip
        assert corr is not None
        points = triangulate(P1, P2, corr.m1_px, corr.m2_px)
        errors.append(np.asarray(KDTree(resample(truth, 0.2)).query(points)[0]))
    return np.concatenate(errors)


@pytest.mark.parametrize(("heading_a", "heading_b"), [(10.0, 130.0), (30.0, 150.0)])
def test_epipolar_beats_curvature_on_exact_projections(heading_a, heading_b):
    scene = make_scene(5, heading_a_deg=heading_a, heading_b_deg=heading_b, noise_px=0.0,
                       rounded=False)  # fmt: skip
    epi = _raw_errors_um(scene, CorrespondConfig())
    curv = _raw_errors_um(scene, CorrespondConfig(matcher="curvature"))
    # Exact sub-pixel skeletons: epipolar crossings are exact where the fibre meets the lines
    # at an angle; the curvature pairing errs by the arc-length mismatch between its anchors.
    assert np.median(epi) < 0.3
    assert np.median(curv) > 2 * np.median(epi)
    assert np.percentile(epi, 90) < 5.0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_along_the_epipolar_lines_the_depth_fallback_beats_the_curvature_one(seed):
    # B runs nearly along image columns, i.e. along the epipolar lines, where crossings cannot
    # place it; on pixel skeletons the arc-length pairing of the curvature fallback then errs
    # by pixels along the lines (about 14 µm of height each), the height fit much less.
    scene = make_scene(seed, heading_a_deg=10.0, heading_b_deg=92.0, noise_px=0.3)
    depth = _raw_errors_um(scene, CorrespondConfig())
    curv = _raw_errors_um(scene, CorrespondConfig(fallback="curvature"))
    assert np.mean(depth) < 10.0
    assert np.mean(depth) < np.mean(curv)


@pytest.mark.parametrize("sub_pixel", [True, False])
@pytest.mark.parametrize("seed", [0, 1])
def test_height_is_held_where_a_fibre_ends_along_the_epipolar_lines(seed, sub_pixel):
    # B crosses the flat A at 150 degrees, drapes 10 µm over it, then within 150 µm turns to
    # run along the epipolar lines (image columns) for its last 900 µm, flat at 4 µm: there
    # no crossing measures it. A wide window beyond the last crossing sees them on one side
    # only; its parabola (sub-pixel centrelines) or line (skeletons) carried the drape's
    # flank on (90-110 and 11-13 µm off at the far end); the height is held instead.
    rig = random_rig(np.random.default_rng(seed))
    calib = rig.calibration()
    P1, P2 = calib.camera_pair("N")
    s = np.arange(-500.0, 1050.0, 1.0)
    t = np.clip((s - 50.0) / 150.0, 0.0, 1.0)
    heading = np.deg2rad(150.0 + (92.0 - 150.0) * (3 * t**2 - 2 * t**3))
    x, y = np.cumsum(np.cos(heading)), np.cumsum(np.sin(heading))
    i0 = int(np.argmin(np.abs(s)))
    z = 4.0 + 10.0 * np.exp(-0.5 * (s / 60.0) ** 2)
    b = rig.to_frame("N", np.c_[x - x[i0], y - y[i0], z])
    s_a = np.arange(-800.0, 800.0, 1.0)
    a_stage = np.c_[s_a * np.cos(np.deg2rad(10.0)), s_a * np.sin(np.deg2rad(10.0)), 0 * s_a + 4]
    a = rig.to_frame("N", a_stage)
    f1 = tuple(project(P1, f) for f in (a, b))
    f2 = tuple(project(P2, f) for f in (a, b))
    sigmas = (tuple(np.full(len(f), 0.05) for f in f1), tuple(np.full(len(f), 0.05) for f in f2))
    corr = epipolar.match_fibers(
        f1, f2, P1, P2, CorrespondConfig(), pixel_size_um=calib.pixel_size_um(),
        t_c_px=calib.t_c_px, sigma1_px=sigmas[0] if sub_pixel else None,
        sigma2_px=sigmas[1] if sub_pixel else None,
    )  # fmt: skip
    assert corr[1] is not None and corr[1].epipolar_share < 0.5
    points = triangulate(P1, P2, corr[1].m1_px, corr[1].m2_px)
    _, nearest = KDTree(b[:, :2]).query(points[:, :2])
    error = points[:, 2] - b[nearest, 2]
    tail = s[nearest] > 250.0
    assert np.count_nonzero(tail) > 300
    assert np.max(np.abs(error[tail])) < 5.0
    assert np.max(np.abs(error[~tail])) < 5.0


def test_epipolar_pairs_lie_on_their_epipolar_lines_and_run_forward():
    scene = make_scene(2, scale=0.5)
    P1, P2 = scene.calib.camera_pair("N")
    F = fundamental_matrix(P1, P2)
    corr = match_fiber(scene.bond1.fibers_px[1], scene.bond2.fibers_px[1], P1, P2,
                       CorrespondConfig(), pixel_size_um=scene.calib.pixel_size_um(),
                       t_c_px=scene.calib.t_c_px)  # fmt: skip
    assert corr is not None and 0 < corr.epipolar_share <= 1
    h1 = np.c_[corr.m1_px, np.ones(len(corr.m1_px))]
    h2 = np.c_[corr.m2_px, np.ones(len(corr.m2_px))]
    lines = h1 @ F.T
    dist = np.abs(np.sum(lines * h2, axis=1)) / np.hypot(lines[:, 0], lines[:, 1])
    assert dist.max() < 1e-3
    assert np.all(np.diff(corr.s1_px) > 0)


def test_too_short_a_fibre_has_no_correspondence():
    scene = make_scene(1, scale=0.5)
    P1, P2 = scene.calib.camera_pair("N")
    stub = scene.bond1.fibers_px[0][:6]
    got = match_fiber(
        stub,
        scene.bond2.fibers_px[0][:6],
        P1,
        P2,
        CorrespondConfig(),
        pixel_size_um=scene.calib.pixel_size_um(),
        t_c_px=scene.calib.t_c_px,
    )
    assert got is None


# Lines x = u in C2 for a C1 point (u, v): F @ [u, v, 1] = (1, 0, -u).
_VERTICAL_LINES = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])


@pytest.mark.parametrize("crossings", [epipolar_crossings, epipolar_crossings_dense])
def test_crossing_nearest_the_guess_wins_and_ties_go_to_the_lower_index(crossings):
    # A zigzag between x = 0 and x = 10: the line x = 5 crosses segment k at index k + 0.5.
    zigzag = np.c_[np.tile([0.0, 10.0], 4), np.arange(8.0)]
    c1 = np.array([[5.0, 0.0], [5.0, 1.0], [5.0, 2.0], [2.5, 3.0]])
    guess = np.array([2.0, 2.0, 6.9, 0.0])
    j, sin_angle = crossings(c1, zigzag, _VERTICAL_LINES, guess, max_jump=0.5)
    # 1.5 and 2.5 are both 0.5 from 2.0 (the lower wins); 6.5 is 0.4 from 6.9; x = 2.5 crosses
    # at k + 0.25 (even k) or k + 0.75 (odd k): 0.25 is 0.25 from 0.
    np.testing.assert_allclose(j, [1.5, 1.5, 6.5, 0.25], atol=1e-12)
    # Segments run at 1 px up per 10 px across: the vertical line meets them at sin = 10/sqrt(101).
    np.testing.assert_allclose(sin_angle, 10 / np.sqrt(101), atol=1e-12)
    j, sin_angle = crossings(c1, zigzag, _VERTICAL_LINES, guess, max_jump=0.45)
    np.testing.assert_allclose(j, [np.nan, np.nan, 6.5, 0.25], atol=1e-12)
    assert sin_angle[0] == sin_angle[1] == 0.0


@pytest.mark.parametrize("seed", range(6))
def test_band_crossings_equal_the_dense_reference_on_wiggly_fibres(seed):
    rng = np.random.default_rng(seed)
    scene = make_scene(seed, scale=0.5, noise_px=0.3)
    P1, P2 = scene.calib.camera_pair("N")
    F = fundamental_matrix(P1, P2)
    for k in range(2):
        c1 = smooth_resample(np.asarray(scene.bond1.fibers_px[k], float), 1.5)
        c2 = smooth_resample(np.asarray(scene.bond2.fibers_px[k], float), 1.5)
        # A C2 fibre wiggling across the lines gives many crossings per line; guesses scattered
        # beyond both ends test the band's clipping.
        c2 = c2 + rng.normal(0, 3.0, c2.shape)
        guess = rng.uniform(-30, len(c2) + 30, len(c1))
        for max_jump in (0.5, 7.0, 40.0, 1e4):
            j_band, sin_band = epipolar_crossings(c1, c2, F, guess, max_jump=max_jump)
            j_dense, sin_dense = epipolar_crossings_dense(c1, c2, F, guess, max_jump=max_jump)
            np.testing.assert_array_equal(np.isnan(j_band), np.isnan(j_dense))
            assert np.count_nonzero(~np.isnan(j_band)) > 0
            np.testing.assert_allclose(j_band, j_dense, rtol=0, atol=1e-9)
            np.testing.assert_allclose(sin_band, sin_dense, rtol=0, atol=1e-9)
            has = ~np.isnan(j_band)
            X_band = triangulate(P1, P2, c1[has], point_at(c2, j_band[has]))
            X_dense = triangulate(P1, P2, c1[has], point_at(c2, j_dense[has]))
            np.testing.assert_allclose(X_band, X_dense, rtol=0, atol=1e-9)


@pytest.mark.parametrize("seed", [3, 4])
def test_bonds_matched_with_the_band_equal_the_dense_reference(seed):
    # The whole matcher, depth fallback and plane fit included, on both fibres of a bond.
    scene = make_scene(seed, scale=0.5, noise_px=0.3)
    P1, P2 = scene.calib.camera_pair("N")
    args = (scene.bond1.fibers_px, scene.bond2.fibers_px, P1, P2, CorrespondConfig())
    kw = dict(pixel_size_um=scene.calib.pixel_size_um(), t_c_px=scene.calib.t_c_px)
    band = epipolar.match_fibers(*args, **kw)
    dense = epipolar.match_fibers(*args, **kw, crossings=epipolar_crossings_dense)
    assert len(band) == 2 and all(c is not None for c in band)
    for got, want in zip(band, dense, strict=True):
        assert got is not None and want is not None
        for name in ("m1_px", "m2_px", "s1_px", "anchors"):
            np.testing.assert_allclose(getattr(got, name), getattr(want, name), rtol=0, atol=1e-9)
        assert got.epipolar_share == want.epipolar_share
        X_got = triangulate(P1, P2, got.m1_px, got.m2_px)
        np.testing.assert_allclose(X_got, triangulate(P1, P2, want.m1_px, want.m2_px), atol=1e-9)


def test_monotone_chain_is_as_long_as_the_quadratic_dynamic_programme_finds():
    rng = np.random.default_rng(7)
    for n in (1, 2, 7, 60, 300):
        # Few distinct values: many ties in both columns, which a strict chain must skip.
        pairs = rng.integers(0, max(2, n // 3), size=(n, 2)).astype(np.float64)
        chain = monotone(pairs)
        assert np.all(np.diff(chain[:, 0]) > 0) and np.all(np.diff(chain[:, 1]) > 0)
        best = np.ones(n, dtype=int)  # longest chain ending at each pair, by rising column 0
        for i in np.argsort(pairs[:, 0], kind="stable"):
            for j in range(n):
                if pairs[j, 0] < pairs[i, 0] and pairs[j, 1] < pairs[i, 1]:
                    best[i] = max(best[i], best[j] + 1)
        assert len(chain) == best.max()
