"""Rendering: truth lands on bright pixels, per-case topology at T, dust, polarizers, occlusion."""

import cv2
import numpy as np
import pytest

from recon.camera import project
from workbench.synth.bond import Look, SyntheticBond, SyntheticFiber, bond_truth, make_bond
from workbench.synth.render import render_at_angle, render_pair
from workbench.synth.rig import random_rig

T_DN = 30  # Table I low threshold
D_PX = 100  # Table I maximum trash diameter at full resolution


@pytest.fixture(scope="module")
def rig_half():
    return random_rig(np.random.default_rng(21), scale=0.5)


def _centerline_pixels(truth, rig, camera, image):
    points = np.vstack([f.centerline_um for f in truth.fibers.values()])
    m = np.rint(project(rig.P(camera, truth.frame), points)).astype(int)
    h, w = image.shape
    inside = (m[:, 0] >= 0) & (m[:, 0] < w) & (m[:, 1] >= 0) & (m[:, 1] < h)
    return m[inside]


def _objects(image):
    """8-connected objects at T: (labels, stats, bounding-box diagonals)."""
    _, labels, stats, _ = cv2.connectedComponentsWithStats(
        (image > T_DN).astype(np.uint8), connectivity=8
    )
    return labels, stats, np.hypot(stats[:, 2], stats[:, 3])


def _fibre_and_dust(image, truth, rig, camera):
    labels, stats, diag = _objects(image)
    m = _centerline_pixels(truth, rig, camera, image)
    fibre = set(np.unique(labels[m[:, 1], m[:, 0]]).tolist()) - {0}
    dust = [i for i in range(1, len(stats)) if i not in fibre]
    return fibre, dust, stats, diag


@pytest.mark.slow
def test_full_resolution_truth_on_bright_pixels_and_small_dust():
    rig = random_rig(np.random.default_rng(5), scale=1.0)
    bond = make_bond(np.random.default_rng(50), rig, "legal")
    images = render_pair(bond, rig, np.random.default_rng(51))
    truth = bond_truth(bond, rig)
    assert images[0].shape == (2056, 2452) and images[0].dtype == np.uint8
    for camera, image in zip(("C1", "C2"), images, strict=True):
        background = float(np.median(image))
        assert 1 <= background <= 12
        m = _centerline_pixels(truth, rig, camera, image)
        assert len(m) == sum(len(f.centerline_um) for f in truth.fibers.values())
        on = image[m[:, 1], m[:, 0]] > background + 25
        assert on.mean() >= 0.95
        fibre, dust, _, diag = _fibre_and_dust(image, truth, rig, camera)
        assert len(fibre) == 1
        assert dust, "some dust specks are brighter than T"
        assert max(diag[i] for i in dust) < D_PX


CASE_OBJECTS = {"legal": 1, "t-junction": 1, "separate": 2, "triple": 1, "border": 1}


@pytest.mark.parametrize("case", list(CASE_OBJECTS))
def test_binary_topology_per_case(rig_half, case):
    for seed in (1, 2):
        bond = make_bond(np.random.default_rng(seed), rig_half, case)
        truth = bond_truth(bond, rig_half)
        images = render_pair(bond, rig_half, np.random.default_rng(seed + 100))
        for camera, image in zip(("C1", "C2"), images, strict=True):
            fibre, dust, stats, diag = _fibre_and_dust(image, truth, rig_half, camera)
            assert len(fibre) == CASE_OBJECTS[case]
            # Dust scales with the image: below D at full resolution, D/2 here.
            assert all(diag[i] < D_PX * 0.5 for i in dust)
            h, w = image.shape
            touches = any(
                stats[i, 0] == 0
                or stats[i, 1] == 0
                or stats[i, 0] + stats[i, 2] == w
                or stats[i, 1] + stats[i, 3] == h
                for i in fibre
            )
            if case == "border":
                assert touches
            else:
                assert not touches
            m = _centerline_pixels(truth, rig_half, camera, image)
            assert np.mean(image[m[:, 1], m[:, 0]] > T_DN) >= 0.95


def _straight(name, start, angle_rad, length_um, z_um, width_um, brightness, floor):
    s = np.arange(0.0, length_um + 1e-9, 2.5)
    d = np.array([np.cos(angle_rad), np.sin(angle_rad), 0.0])
    line = np.asarray(start, float) + s[:, None] * d
    line[:, 2] = z_um
    return SyntheticFiber(name, line, width_um, 6.0, brightness, floor, np.ones(len(line)))


def _look():
    return Look(
        blur_sigma_um=3.0,
        background_dn=np.full((2, 4, 5), 5.0),
        gain_e_per_dn=1e6,
        read_noise_dn=1e-3,
        transmission=0.3,
        polarizer_rad=0.0,
    )


def _level(image, rig, points):
    m = np.rint(project(rig.P_stage["C1"], points)).astype(int)
    return float(np.median(image[m[:, 1], m[:, 0]]))


def test_brightness_follows_crossed_polarizers(rig_half):
    # Along the polarizer: I0 * b; at 45 degrees: I0; at 22.5 degrees: I0 * (b + (1 - b) / 2).
    fibers = tuple(
        _straight(n, [-1500.0, y, 3.0], a, 1000.0, 3.0, 36.0, 200.0, 0.3)
        for n, y, a in (("A", -800.0, 0.0), ("B", 0.0, np.pi / 4), ("C", 800.0, np.pi / 8))
    )
    bond = SyntheticBond("separate", fibers, "B", (), _look())
    image, _ = render_pair(bond, rig_half, np.random.default_rng(0))
    levels = [_level(image, rig_half, f.centerline_um[50:-50]) for f in fibers]
    assert levels[0] == pytest.approx(200 * 0.3 + 0.3 * 5, abs=4)
    assert levels[1] == pytest.approx(200 + 0.3 * 5, abs=4)
    assert levels[2] == pytest.approx(200 * (0.3 + 0.7 / 2) + 0.3 * 5, abs=4)


def test_top_fibre_occludes_bottom_one_without_a_dark_hole(rig_half):
    r = 600.0 / np.sqrt(2)
    bottom = _straight("A", [-r, -r, 3.0], np.pi / 4, 1200.0, 3.0, 40.0, 200.0, 0.3)
    top = _straight("B", [-r, r, 9.0], -np.pi / 4, 1200.0, 9.0, 40.0, 100.0, 0.3)
    bond = SyntheticBond("legal", (bottom, top), "B", (), _look())
    image, _ = render_pair(bond, rig_half, np.random.default_rng(0))
    crossing = _level(image, rig_half, np.array([[0.0, 0.0, 9.0]]))
    alone_bottom = _level(image, rig_half, bottom.centerline_um[:40])
    alone_top = _level(image, rig_half, top.centerline_um[:40])
    # Top over bottom: I_top + t * I_bottom = 100 + 0.3 * 200, below the bottom fibre alone.
    assert crossing == pytest.approx(160, abs=6)
    assert alone_top < crossing < alone_bottom


def test_same_generator_same_pixels(rig_half):
    bond = make_bond(np.random.default_rng(3), rig_half, "legal")
    a = render_pair(bond, rig_half, np.random.default_rng(7))
    b = render_pair(bond, rig_half, np.random.default_rng(7))
    c = render_pair(bond, rig_half, np.random.default_rng(8))
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert np.any(a[0] != c[0])
    # The two views differ mainly by the C1 -> C2 translation t_c.
    assert not np.array_equal(a[0], a[1])


def test_render_at_angle_turns_the_bond_and_its_truth(rig_half):
    bond = make_bond(np.random.default_rng(6), rig_half, "legal")
    c1, c2, truth = render_at_angle(bond, rig_half, np.random.default_rng(1), np.pi / 3)
    straight = bond_truth(bond, rig_half)
    assert truth.extra["alpha_rad"] == pytest.approx(np.pi / 3)
    p0 = rig_half.to_stage("N", straight.fibers["A"].centerline_um[:1])[0]
    p1 = rig_half.to_stage("N", truth.fibers["A"].centerline_um[:1])[0]
    turn = np.angle(complex(p1[0], p1[1]) / complex(p0[0], p0[1]))
    assert turn == pytest.approx(np.pi / 3, abs=1e-9)
    assert np.hypot(*p1[:2]) == pytest.approx(np.hypot(*p0[:2]))
    for camera, image in (("C1", c1), ("C2", c2)):
        m = _centerline_pixels(truth, rig_half, camera, image)
        assert np.mean(image[m[:, 1], m[:, 0]] > T_DN) >= 0.95
    same = render_pair(bond, rig_half, np.random.default_rng(1), alpha_rad=np.pi / 3)
    np.testing.assert_array_equal(same[0], c1)
