"""Correspondence matchers (III.C): hand-checkable kernels, then exact stereo projections."""

import numpy as np
import pytest
from scipy.spatial import KDTree

from recon.camera import project, triangulate
from recon.correspond import (
    CorrespondConfig,
    extrema,
    fundamental_matrix,
    k_curvature,
    match_fiber,
    monotone,
    pairs_from_anchors,
)
from recon.polyline import resample
from tests.recon._scenes import make_scene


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
