"""Pairing the fibres of C1 and C2 (III.B) on hand-made stereo scenes with known truth."""

import numpy as np
import pytest

from recon.pairing import orient_like, pair_fibers
from recon.params import PairingConfig
from recon.types import BondSkeleton2D
from tests.recon._scenes import make_scene, swap_and_reverse


@pytest.fixture(scope="module")
def scene():
    return make_scene(3, scale=0.5)


@pytest.mark.parametrize(("swap", "reverse"), [(False, False), (True, False), (False, True),
                                               (True, True)])  # fmt: skip
def test_pairing_undoes_a_swap_and_a_reversal(scene, swap, reverse):
    bond2 = swap_and_reverse(scene.bond2, swap=swap, reverse=reverse)
    pixel_um = scene.calib.pixel_size_um()
    got = pair_fibers(scene.bond1, bond2, scene.calib.t_c_px, PairingConfig(),
                      pixel_size_um=pixel_um)  # fmt: skip
    assert got.reason is None
    assert got.swapped is swap
    assert got.reversed == (reverse, reverse)
    assert got.fibers_c2_px is not None
    for mine, truth in zip(got.fibers_c2_px, scene.bond2.fibers_px, strict=True):
        np.testing.assert_array_equal(mine, truth)
    # The right partner is near (parallax of a raised fibre, a few px), the wrong one far.
    assert got.mean_px[0, int(swap)] < 10 and got.mean_px[0, 1 - int(swap)] > 50
    assert got.ratio < 0.1


def test_two_copies_of_one_fibre_are_ambiguous(scene):
    f2 = scene.bond2.fibers_px[0]
    bond2 = BondSkeleton2D((f2, f2.copy()), scene.bond2.branches_px,
                           scene.bond2.branch_points_px, scene.bond2.end_points_px,
                           scene.bond2.crossing_px)  # fmt: skip
    got = pair_fibers(scene.bond1, bond2, scene.calib.t_c_px, PairingConfig(),
                      pixel_size_um=scene.calib.pixel_size_um())  # fmt: skip
    assert got.reason == "pairing" and got.fibers_c2_px is None
    assert got.ratio == pytest.approx(1.0)


def test_a_pair_far_from_t_c_is_implausible(scene):
    pixel_um = scene.calib.pixel_size_um()
    shift = 150.0 / pixel_um  # 150 µm off, beyond the 100 µm limit
    bond2 = BondSkeleton2D(
        tuple(f + np.array([shift, 0.0]) for f in scene.bond2.fibers_px),  # type: ignore[arg-type]
        scene.bond2.branches_px, scene.bond2.branch_points_px, scene.bond2.end_points_px,
        scene.bond2.crossing_px,
    )  # fmt: skip
    config = PairingConfig()
    got = pair_fibers(scene.bond1, bond2, scene.calib.t_c_px, config, pixel_size_um=pixel_um)
    assert got.reason == "pairing"
    loose = PairingConfig(pairing_max_mean_um=300.0)
    assert pair_fibers(scene.bond1, bond2, scene.calib.t_c_px, loose,
                       pixel_size_um=pixel_um).reason is None  # fmt: skip


def test_orient_like_reverses_by_end_points():
    ref = np.array([[0.0, 0], [10, 0]])
    fiber = np.array([[11.0, 1], [5, 0], [1, 1]])
    got, flipped = orient_like(ref, fiber)
    assert flipped
    np.testing.assert_array_equal(got, fiber[::-1])
    same, flipped = orient_like(ref, fiber[::-1])
    assert not flipped
    np.testing.assert_array_equal(same, fiber[::-1])
