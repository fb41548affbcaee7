"""Triangulated fibres: smoothing, resampling, bond point and export, against exact truth."""

from dataclasses import replace

import numpy as np
import open3d as o3d
import pytest

from recon.correspond import match_fibers
from recon.params import CorrespondConfig, ReconstructConfig
from recon.polyline import resample
from recon.reconstruct import (
    DISPARITY_PX,
    end_points,
    reconstruct_fibers,
    smooth_fiber,
    to_lineset,
    write_lineset_ply,
)
from recon.types import Fibers3D
from tests.recon._scenes import make_scene


def _sym_um(a, b):
    from scipy.spatial import KDTree

    a, b = resample(a, 0.5), resample(b, 0.5)
    return 0.5 * (np.mean(KDTree(b).query(a)[0]) + np.mean(KDTree(a).query(b)[0]))


def test_resample_spacing_and_ends():
    line = np.array([[0.0, 0, 0], [12, 0, 0], [12, 7, 0]])
    got = resample(line, 5.0)
    steps = np.linalg.norm(np.diff(got, axis=0), axis=1)
    assert steps.max() <= 5.0 + 1e-9
    np.testing.assert_allclose(got[[0, -1]], line[[0, -1]])
    assert len(got) == 5  # 19 µm of length in ceil(19 / 5) = 4 equal steps


def test_smoothing_keeps_a_sloped_line_and_shrinks_z_noise():
    rng = np.random.default_rng(0)
    s = np.arange(400.0)
    line = np.c_[2.0 * s, 0.5 * s, 0.05 * s + 10]
    noisy = line + np.c_[np.zeros((400, 2)), rng.normal(0, 5.0, 400)]
    config = ReconstructConfig()
    np.testing.assert_allclose(smooth_fiber(line, s, config, um_per_s=2.0), line, atol=1e-9)
    smoothed = smooth_fiber(noisy, s, config, um_per_s=2.0)
    # sigma 20 µm = 10 samples: the noise std drops by about sqrt(2 sqrt(pi) 10) ~ 6.
    assert np.std(smoothed[:, 2] - line[:, 2]) < 5.0 / 3


@pytest.mark.parametrize("seed", [0, 4])
def test_reconstructed_fibres_follow_the_truth(seed):
    scene = make_scene(seed, noise_px=0.3)
    P1, P2 = scene.calib.camera_pair("N")
    pixel_um = scene.calib.pixel_size_um()
    corr = match_fibers(
        scene.bond1.fibers_px,
        scene.bond2.fibers_px,
        P1,
        P2,
        CorrespondConfig(),
        pixel_size_um=pixel_um,
        t_c_px=scene.calib.t_c_px,
    )
    assert corr[0] is not None and corr[1] is not None
    fibers = reconstruct_fibers(corr[0], corr[1], P1, P2, ReconstructConfig(), frame="N",
                                pixel_size_um=pixel_um)  # fmt: skip
    assert fibers.frame == "N"
    for got, truth in ((fibers.fiber_a_um, scene.fiber_a_um), (fibers.fiber_b_um,
                                                                scene.fiber_b_um)):  # fmt: skip
        assert np.linalg.norm(np.diff(got, axis=0), axis=1).max() <= 5.0 + 1e-9
        assert _sym_um(got, truth) < 8.0
    assert np.linalg.norm(fibers.bond_point_um - scene.bond_point_um) < 15.0
    ends = end_points(fibers)
    np.testing.assert_array_equal(ends[0], fibers.fiber_a_um[0])
    np.testing.assert_array_equal(ends[3], fibers.fiber_b_um[-1])


def test_lineset_and_ply_round_trip(tmp_path):
    a = np.c_[np.arange(5.0), np.zeros(5), np.zeros(5)]
    b = np.c_[np.full(3, 2.0), np.arange(3.0) - 1, np.full(3, 8.0)]
    fibers = Fibers3D("N", a, b, np.array([2.0, 0, 4]))
    lineset = to_lineset(fibers)
    assert len(lineset.points) == 8 and len(lineset.lines) == 4 + 2
    path = write_lineset_ply(tmp_path / "fibres.ply", fibers)
    back = o3d.io.read_line_set(str(path))
    np.testing.assert_allclose(np.asarray(back.points), np.concatenate([a, b]))
    np.testing.assert_array_equal(np.asarray(back.lines)[4], [5, 6])
    assert [p.name for p in tmp_path.iterdir()] == ["fibres.ply"]  # no temporary left behind


def test_point_uncertainty_carries_the_centrelines_own_disparity_sigma():
    # Exact sub-pixel projections: no spread, no reprojection residual, so the uncertainty is
    # the disparity term alone: the pair's 1-sigma times the move for a pixel of disparity.
    scene = make_scene(2, noise_px=0.0, rounded=False)
    P1, P2 = scene.calib.camera_pair("N")
    pixel_um = scene.calib.pixel_size_um()
    f1, f2 = scene.bond1.fibers_px, scene.bond2.fibers_px

    def pairs(sigma1, sigma2):
        corr = match_fibers(
            f1, f2, P1, P2, CorrespondConfig(), pixel_size_um=pixel_um,
            t_c_px=scene.calib.t_c_px, sigma1_px=sigma1, sigma2_px=sigma2,
        )  # fmt: skip
        assert corr[0] is not None and corr[1] is not None
        return corr[0], corr[1]

    def fibres(a, b):
        return reconstruct_fibers(a, b, P1, P2, ReconstructConfig(), frame="N",
                                  pixel_size_um=pixel_um)  # fmt: skip

    uniform = [tuple(np.full(len(f), 0.05) for f in fs) for fs in (f1, f2)]
    corr = pairs(*uniform)
    assert corr[0].disparity_sigma_px is not None
    np.testing.assert_allclose(corr[0].disparity_sigma_px, np.hypot(0.05, 0.05))
    measured = fibres(*corr)
    # The same pairs as skeleton pixels (no sigma of their own): the 0.4 px term.
    skeleton = fibres(*(replace(c, disparity_sigma_px=None) for c in corr))
    assert skeleton.sigma_a_um is not None and np.median(skeleton.sigma_a_um) > 2.0
    # 0.05 px in each view: hypot(0.05, 0.05) / 0.4 of the skeleton pixels' uncertainty. The
    # other terms (the fit's spread, some tenths of a µm where heights are held towards an
    # end) add in quadrature: the ratio is the disparity sigmas' where they vanish, above it
    # elsewhere.
    expected = np.hypot(0.05, 0.05) / DISPARITY_PX
    for got, old in ((measured.sigma_a_um, skeleton.sigma_a_um),
                     (measured.sigma_b_um, skeleton.sigma_b_um)):  # fmt: skip
        assert got is not None and old is not None
        assert np.median(got / old) == pytest.approx(expected, rel=0.02)
        assert np.all(got / old >= expected * (1 - 1e-6))
    # C1 bridges A over its middle third (0.25 px): there A's uncertainty grows accordingly.
    bridged_a = np.full(len(f1[0]), 0.05)
    third = len(bridged_a) // 3
    bridged_a[third : 2 * third] = 0.25
    bridged = fibres(*pairs((bridged_a, uniform[0][1]), uniform[1]))
    assert bridged.sigma_a_um is not None and measured.sigma_a_um is not None
    n = len(bridged.sigma_a_um)
    middle = slice(n // 2 - n // 20, n // 2 + n // 20)
    ratio = bridged.sigma_a_um[middle] / measured.sigma_a_um[middle]
    np.testing.assert_allclose(ratio, np.hypot(0.25, 0.05) / np.hypot(0.05, 0.05), rtol=0.05)
    assert bridged.sigma_b_um is not None and measured.sigma_b_um is not None
    assert np.median(bridged.sigma_b_um / measured.sigma_b_um) == pytest.approx(1.0, rel=0.02)
