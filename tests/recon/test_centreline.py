"""Sub-pixel centrelines from the grey image, and the bond height they give, against truth."""

import cv2
import numpy as np
import pytest

from recon.centreline import refine_centreline
from recon.detect import detect_bond
from recon.io.images import read_image
from recon.params import CorrespondConfig, DetectConfig, PreprocessConfig
from workbench.study.morphology import bond_morphology
from workbench.synth.bond import Look, SyntheticBond, SyntheticFiber, bond_truth
from workbench.synth.render import render_pair
from workbench.synth.rig import random_rig


def _straight_fibre_image(v0: float, slope: float, width_px: float, blur_px: float, rng):
    """A bright band of ``width_px`` about v = v0 + slope (u - 200), blurred, with noise, uint8.

    Each pixel's coverage is integrated on a 16 x 16 sub-grid, so the band's centre is exact.
    """
    h, w, k = 200, 400, 16
    sub = (np.arange(k) + 0.5) / k - 0.5
    u = (np.arange(w)[None, :, None, None] + sub[None, None, None, :]).astype(np.float32)
    v = (np.arange(h)[:, None, None, None] + sub[None, None, :, None]).astype(np.float32)
    distance = np.abs(v - (v0 + slope * (u - 200))) / np.sqrt(1 + slope**2)
    cover = (distance <= width_px / 2).mean(axis=(2, 3))
    image = 8.0 + 150.0 * cv2.GaussianBlur(cover.astype(np.float32), (0, 0), blur_px)
    return np.clip(np.rint(image + rng.normal(0, 1.5, image.shape)), 0, 255).astype(np.uint8)


@pytest.mark.parametrize("v0", [100.0, 100.3, 100.5, 100.77])
def test_a_straight_fibre_is_located_to_a_twentieth_of_a_pixel(tmp_path, v0):
    rng = np.random.default_rng(int(v0 * 100))
    slope = 0.02
    path = tmp_path / "fibre.png"
    cv2.imwrite(str(path), _straight_fibre_image(v0, slope, 9.0, 1.5, rng))
    image = read_image(path, size=(400, 200))
    u = np.arange(20.0, 380.0)
    skeleton = np.c_[u, np.rint(v0 + slope * (u - 200))]  # what a thinning would give
    line = refine_centreline(image, skeleton, half_window_px=15.0)
    inner = line.points_px[20:-20]
    # distance to the true centre line, across it
    true_v = v0 + slope * (inner[:, 0] - 200)
    error = np.abs(inner[:, 1] - true_v) / np.sqrt(1 + slope**2)
    assert np.median(error) < 0.05 and error.max() < 0.15
    assert np.all(line.measured[20:-20])
    assert line.width_px == pytest.approx(9.0, abs=0.75)
    # the skeleton itself is off by the rounding (up to half a pixel)
    skeleton_error = np.abs(np.rint(v0 + slope * (inner[:, 0] - 200)) - true_v)
    if v0 % 1:
        assert np.median(skeleton_error) > 0.15


def test_a_gap_in_the_edges_is_bridged_from_both_sides(tmp_path):
    rng = np.random.default_rng(5)
    image = _straight_fibre_image(100.4, 0.0, 9.0, 1.5, rng)
    image[70:131, 180:220] = 230  # a flat bright patch hides both edges (no edge in reach)
    u = np.arange(20.0, 380.0)
    line = refine_centreline(image, np.c_[u, np.full(u.size, 100.0)], half_window_px=15.0)
    middle = np.abs(line.points_px[:, 0] - 200) < 12  # the patch's own edges blur 3 px in
    clear = np.abs(line.points_px[:, 0] - 200) > 30
    assert not np.any(line.measured[middle]) and np.all(line.measured[clear][20:-20])
    assert np.all(np.abs(line.points_px[middle, 1] - 100.4) < 0.1)
    assert np.all(line.sigma_px[middle] > line.sigma_px[clear].max())


def _straight_bond(rig, *, thickness_a_um: float, thickness_b_um: float, angle_deg: float):
    """A along x on the plane; B at ``angle_deg`` from x draped over A (smoothstep, 60 µm)."""
    s = np.arange(-700.0, 700.0, 2.5)
    a_xy = np.c_[s, np.zeros_like(s)] + [0.0, 40.0]
    turn = np.deg2rad(angle_deg)
    b_xy = np.c_[s * np.cos(turn), s * np.sin(turn)] + [0.0, 40.0]
    width_a, width_b, ramp = 30.0, 26.0, 60.0
    d = np.abs(b_xy[:, 1] - 40.0)  # distance to A's centreline
    x = np.clip((width_a / 2 + ramp - d) / ramp, 0.0, 1.0)
    z_b = thickness_a_um * x * x * (3 - 2 * x) + thickness_b_um / 2
    a = np.c_[a_xy, np.full(len(s), thickness_a_um / 2)]
    b = np.c_[b_xy, z_b]

    def fibre(name, line, width, thickness):
        return SyntheticFiber(name, line, width, thickness, 180.0, 0.3, np.ones(len(line)))

    look = Look(
        blur_sigma_um=3.0,
        background_dn=np.full((2, 4, 5), 5.0),
        gain_e_per_dn=6.0,
        read_noise_dn=1.5,
        transmission=0.3,
        polarizer_rad=0.0,
    )
    fibres = (fibre("A", a, width_a, thickness_a_um), fibre("B", b, width_b, thickness_b_um))
    return SyntheticBond("legal", fibres, "B", (), look)


@pytest.mark.parametrize("thickness", [(6.0, 6.0), (10.0, 8.0)])
def test_the_bond_height_of_two_straight_fibres_is_within_two_micrometres(thickness):
    rng = np.random.default_rng(17)
    rig = random_rig(rng)
    bond = _straight_bond(rig, thickness_a_um=thickness[0], thickness_b_um=thickness[1],
                          angle_deg=60.0)  # fmt: skip
    truth = bond_truth(bond, rig)
    c1, c2 = render_pair(bond, rig, rng)
    calib = rig.calibration()
    got = detect_bond(c1, c2, calib, DetectConfig(), PreprocessConfig())
    assert got.legal and got.fibers is not None
    true_height = bond_morphology(
        truth.fibers["A"].centerline_um, truth.fibers["B"].centerline_um, truth.bond_point_um
    ).bond_height_um
    assert true_height == pytest.approx(sum(thickness) / 2, abs=0.1)
    height = bond_morphology(
        got.fibers.fiber_a_um, got.fibers.fiber_b_um, got.fibers.bond_point_um
    ).bond_height_um
    assert abs(height - true_height) <= 2.0
    assert np.linalg.norm(got.fibers.bond_point_um - truth.bond_point_um) <= 3.0
    # the skeleton's centrelines, the reference, lose the drape on the same images
    skeleton = DetectConfig(correspond=CorrespondConfig(centreline="skeleton"))
    ref = detect_bond(c1, c2, calib, skeleton, PreprocessConfig())
    assert ref.fibers is not None
