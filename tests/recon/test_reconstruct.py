"""Triangulated fibres: smoothing, resampling, bond point and export, against exact truth."""

import numpy as np
import open3d as o3d
import pytest

from recon.correspond import CorrespondConfig, match_fibers
from recon.polyline import resample
from recon.reconstruct import (
    ReconstructConfig,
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
