"""Dot-grid detection on rendered grids with known true projections."""

import numpy as np
import pytest

from recon.calibration.grid import GRIPPER_LAYOUTS, TARGET_LAYOUT, GridLayout, detect_grid
from recon.camera import project
from workbench.synth.calibration_scene import DotPattern, ImageStyle, render_image
from workbench.synth.rig import random_rig

SCALE = 0.5
STYLE = ImageStyle(blur_px=0.6)


@pytest.fixture(scope="module")
def rig():
    return random_rig(np.random.default_rng(3), scale=SCALE)


def _pattern(rig, layout, yaw_deg, shift_um=(0.0, 0.0), tilt_deg=3.0):
    """A grid centred near the working point (plus shift), turned by yaw and slightly tilted."""
    yaw, tilt = np.deg2rad(yaw_deg), np.deg2rad(tilt_deg)
    ax = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    ay = np.array([-np.sin(yaw) * np.cos(tilt), np.cos(yaw) * np.cos(tilt), np.sin(tilt)])
    centre = rig.to_frame("N", np.array([[shift_um[0], shift_um[1], 300.0]]))[0]
    extent = layout.pitch_um * np.array([layout.n_x - 1, layout.n_y - 1]) / 2
    return DotPattern(layout, centre - extent @ np.stack([ax, ay]), np.stack([ax, ay]))


def _render(rig, patterns, seed=0, camera="C1"):
    rng = np.random.default_rng(seed)
    return render_image(rig.image_size, rig.P(camera, "N"), patterns, rng, style=STYLE)


@pytest.mark.parametrize("frame", ["N", "S", "W"])
@pytest.mark.parametrize("yaw_deg", [0.0, 37.0, 90.0, 200.0, 301.0])
def test_origin_and_orientation_of_every_layout_at_any_turn(rig, frame, yaw_deg):
    layout = GRIPPER_LAYOUTS[frame]
    pattern = _pattern(rig, layout, yaw_deg)
    got = detect_grid(_render(rig, [pattern], seed=int(yaw_deg)), layout)
    assert got.found, got.detail
    P = rig.P("C1", "N")
    true_dots = project(P, pattern.dots_um)
    # Each detected index must be the dot rendered there: the orientation is right.
    want = {tuple(ij): m for ij, m in zip(layout.index, true_dots, strict=True)}
    assert {tuple(ij) for ij in got.index} == set(want)
    pairs = zip(got.index, got.dots_px, strict=True)
    err = np.array([np.linalg.norm(m - want[tuple(ij)]) for ij, m in pairs])
    assert err.max() < 0.15
    origin_err = np.linalg.norm(got.origin_px - project(P, pattern.origin_um[None])[0])
    assert origin_err < 0.05
    assert got.fit_rms_px < 0.1


def test_sub_pixel_accuracy_over_many_sub_pixel_shifts(rig):
    # Shifts of a fraction of a pixel: errors stay far below a pixel and show no bias.
    layout = GRIPPER_LAYOUTS["N"]
    pixel_um = 6000.0 / rig.image_size[0]
    errors = []
    for k in range(8):
        pattern = _pattern(rig, layout, 15.0, shift_um=(k * pixel_um / 8, k * pixel_um / 5))
        got = detect_grid(_render(rig, [pattern], seed=k), layout)
        errors.append(got.origin_px - project(rig.P("C1", "N"), pattern.origin_um[None])[0])
    errors = np.array(errors)
    assert np.abs(errors).max() < 0.05
    assert np.linalg.norm(errors.mean(axis=0)) < 0.02


def test_mirrored_image_still_gives_the_origin(rig):
    layout = GRIPPER_LAYOUTS["W"]
    pattern = _pattern(rig, layout, 60.0)
    image = _render(rig, [pattern])
    got = detect_grid(image, layout)
    mirrored = detect_grid(np.ascontiguousarray(image[:, ::-1]), layout)
    assert got.found and mirrored.found
    width = image.shape[1]
    np.testing.assert_allclose(
        mirrored.origin_px, [width - 1 - got.origin_px[0], got.origin_px[1]], atol=1e-6
    )


def test_target_layout_is_found(rig):
    pattern = _pattern(rig, TARGET_LAYOUT, 123.0, tilt_deg=0.0)
    got = detect_grid(_render(rig, [pattern]), TARGET_LAYOUT)
    assert got.found and len(got.index) == 48


def test_wrong_layout_is_rejected(rig):
    pattern = _pattern(rig, GRIPPER_LAYOUTS["S"], 10.0)
    got = detect_grid(_render(rig, [pattern]), GRIPPER_LAYOUTS["W"])
    assert got.reason == "layout"
    assert np.all(np.isnan(got.origin_px))


def test_empty_image_is_rejected(rig):
    got = detect_grid(_render(rig, []), GRIPPER_LAYOUTS["N"])
    assert got.reason == "no-dots" and not got.found


@pytest.mark.parametrize("yaw_deg", [0.0, 90.0, 135.0])
def test_grid_partly_out_of_view_is_rejected(rig, yaw_deg):
    # Slide the grid across the right border: found while inside, rejected once a dot is cut
    # by the border or lies beyond it.
    layout = GRIPPER_LAYOUTS["N"]
    pixel_um = 6000.0 / rig.image_size[0]
    radius_px = layout.origin_diameter_um / 2 / pixel_um
    edge = rig.image_size[0] - 1
    outcomes = set()
    for shift in np.linspace(2000.0, 3800.0, 13):
        pattern = _pattern(rig, layout, yaw_deg, shift_um=(shift, 0.0))
        got = detect_grid(_render(rig, [pattern]), layout)
        u = project(rig.P("C1", "N"), pattern.dots_um)[:, 0]
        if u.max() < edge - radius_px - 3:
            assert got.found, got.detail
            outcomes.add("found")
        elif u.max() > edge - radius_px + 1 and u.min() < edge - radius_px - 3:
            assert got.reason == "out-of-view", got.detail
            outcomes.add("out-of-view")
    assert outcomes == {"found", "out-of-view"}


def test_two_grids_are_ambiguous(rig):
    layout = GRIPPER_LAYOUTS["S"]
    a = _pattern(rig, layout, 0.0, shift_um=(-1500.0, 0.0))
    b = _pattern(rig, layout, 30.0, shift_um=(1500.0, 0.0))
    got = detect_grid(_render(rig, [a, b]), layout)
    assert got.reason == "ambiguous"


def test_grid_without_origin_mark_is_rejected(rig):
    layout = GRIPPER_LAYOUTS["N"]
    unmarked = GridLayout(layout.n_x, layout.n_y, origin_diameter_um=layout.dot_diameter_um)
    got = detect_grid(_render(rig, [_pattern(rig, unmarked, 45.0)]), layout)
    assert got.reason == "no-origin"
