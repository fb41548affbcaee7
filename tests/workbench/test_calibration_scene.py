"""Synthetic calibration sequences: geometry of the plan, pixels of the rendered images."""

import json
import math

import cv2
import numpy as np
import pytest

from recon.calibration import calibrate_sequence
from recon.calibration.grid import GRIPPER_LAYOUTS
from recon.camera import pixel_size_um, project
from recon.io.calib import CAMERAS, read_calib, write_calib
from recon.io.sequence import read_sequence
from workbench.synth.calibration_scene import (
    SENSOR_NOISE_UM,
    DotPattern,
    ImageStyle,
    plan_calibration,
    render_image,
    synth_calibration,
)
from workbench.synth.clutter import Lighting, SceneClutter, draw_jaw
from workbench.synth.rig import random_rig


@pytest.fixture(scope="module")
def rig():
    return random_rig(np.random.default_rng(12), scale=0.25)


@pytest.fixture(scope="module")
def plan(rig):
    return plan_calibration(rig.calibration(), np.random.default_rng(1))


def test_positions_fill_the_working_volume_inside_both_views(rig, plan):
    truth = plan.calibration
    up = truth.stage.direction
    for frame, patterns in plan.grids.items():
        assert len(patterns) == 32 and patterns[0].layout == GRIPPER_LAYOUTS[frame]
        origins = np.array([p.origin_um for p in patterns])
        spread = np.linalg.svd(origins - origins.mean(axis=0), compute_uv=False)
        assert spread[2] > 0.2 * spread[0]  # far from coplanar: the DLT is well posed
        heights = rig.to_stage(frame, origins) @ np.array([0.0, 0.0, 1.0])
        assert np.ptp(heights) > 1000.0
        for p in patterns:
            for cam in CAMERAS:
                m = project(truth.P[cam][frame], p.dots_um)
                assert np.all(m > 5) and np.all(m < np.array(truth.image_size) - 6)
        # The grid plane is fixed in its frame and tilted a little from the sample plane.
        normal = np.cross(*patterns[0].axes)
        normal_stage = rig.stage_from_frame[frame][:3, :3] @ normal
        tilt = np.degrees(np.arccos(abs(normal_stage @ [0.0, 0.0, 1.0])))
        assert 1.0 < tilt < 7.0
        assert all(np.array_equal(p.axes, patterns[0].axes) for p in patterns)
    assert up @ [0.0, 0.0, 1.0] > 0.99  # frame N is nearly level


def test_readings_carry_small_sensor_noise(plan):
    noise = np.concatenate(
        [plan.readings_um[f] - [p.origin_um for p in plan.grids[f]] for f in plan.grids]
    )
    assert noise.std() == pytest.approx(SENSOR_NOISE_UM, rel=0.2)
    assert np.abs(noise.mean()) < 0.02


def test_target_turns_counter_clockwise_about_the_axis(plan):
    stage = plan.calibration.stage
    r0 = plan.target[0].origin_um - stage.point_um
    assert abs(r0 @ stage.direction) < 1e-6  # on the sample plane
    for angle, pattern in zip(plan.angles_rad, plan.target, strict=True):
        r = pattern.origin_um - stage.point_um
        turned = np.arctan2(np.cross(r0, r) @ stage.direction, r0 @ r)
        assert np.angle(np.exp(1j * (turned - angle))) == pytest.approx(0.0, abs=1e-9)


def test_a_dot_renders_with_its_area_and_its_centre_brightest(rig):
    P = rig.P("C1", "N")
    centre = rig.to_frame("N", np.zeros((1, 3)))[0]
    layout = GRIPPER_LAYOUTS["N"]
    pattern = DotPattern(layout, centre, np.eye(3)[:2])
    quiet = ImageStyle(blur_px=0.6, read_noise_dn=0.0, gain_dn=0.0)
    image = render_image(rig.image_size, P, [pattern], np.random.default_rng(0), style=quiet)
    u, v = np.rint(project(P, pattern.dots_um[1:2])[0]).astype(int)
    pixel_um = pixel_size_um(P, centre)  # the pattern lies in the frame's xy plane
    window = image[v - 12 : v + 13, u - 12 : u + 13].astype(float)
    area_px = np.pi * (layout.dot_diameter_um / 2 / pixel_um) ** 2
    assert window.sum() == pytest.approx(quiet.peak_dn * area_px, rel=0.03)
    assert window[12, 12] == window.max() > 0.9 * quiet.peak_dn
    assert image[:50, :50].max() == 0


def test_rendering_is_seeded(rig):
    P = rig.P("C2", "W")
    pattern = DotPattern(
        GRIPPER_LAYOUTS["W"], rig.to_frame("W", np.zeros((1, 3)))[0], np.eye(3)[:2]
    )
    a, b, c = (
        render_image(rig.image_size, P, [pattern], np.random.default_rng(s)) for s in (1, 1, 2)
    )
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_sequence_on_disk_like_a_given_calibration(tmp_path, rig):
    like = write_calib(tmp_path / "like.json", rig.calibration())
    out = synth_calibration(tmp_path / "seq", like=like, seed=3, scale=0.5)
    sequence = read_sequence(out)
    truth, given = read_calib(tmp_path / "seq" / "calib_true.json"), read_calib(like)
    assert truth.image_size == sequence.image_size == (306, 257)
    # The like cameras, resized: pixel centres map by u' = s (u + 0.5) - 0.5.
    X = rig.to_frame("S", np.array([[100.0, -300.0, 50.0]]))
    for cam in CAMERAS:
        want = 0.5 * (project(given.P[cam]["S"], X) + 0.5) - 0.5
        np.testing.assert_allclose(project(truth.P[cam]["S"], X), want, atol=1e-9)
    assert {f: m.layout for f, m in sequence.manipulators.items()} == GRIPPER_LAYOUTS
    np.testing.assert_array_equal(sequence.tool_offsets_um["W"], given.tool_offsets_um["W"])
    assert sequence.zoom == given.zoom
    images = sorted((tmp_path / "seq").rglob("*.png"))
    assert len(images) == 3 * 2 * 32 + 2 * len(sequence.target.turns)
    image = cv2.imread(
        str(sequence.manipulators["N"].positions[0].images["C1"]), cv2.IMREAD_UNCHANGED
    )
    assert image.dtype == np.uint8 and image.shape == (257, 306)
    assert np.median(image) == 0 and image.max() > 100


def test_background_is_clipped_quantised_read_noise(rig):
    style = ImageStyle(read_noise_dn=0.4)
    image = render_image(
        rig.image_size, rig.P("C1", "N"), [], np.random.default_rng(4), style=style
    )
    share = np.bincount(image.ravel(), minlength=4) / image.size
    # round(max(0, N(0, 0.4 DN))): 1 where the noise exceeds 0.5 DN, 2 beyond 1.5 DN.
    assert share[1] == pytest.approx(0.5 * math.erfc(0.5 / (0.4 * math.sqrt(2))), rel=0.03)
    assert share[2] < 1e-3 and share[3:].sum() == 0


def test_same_seed_same_bytes_whatever_the_workers(tmp_path):
    a = synth_calibration(tmp_path / "a", seed=9, scale=0.2, workers=1).parent
    b = synth_calibration(tmp_path / "b", seed=9, scale=0.2, workers=2).parent
    c = synth_calibration(tmp_path / "c", seed=10, scale=0.2, workers=1).parent
    for name in (
        "sequence.json",
        "calib_true.json",
        "N/c1_00.png",
        "W/c2_31.png",
        "target/c2_05.png",
    ):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    assert (a / "N/c1_00.png").read_bytes() != (c / "N/c1_00.png").read_bytes()


def test_jaw_lies_behind_its_grid_and_reaches_out_of_view(rig):
    P = rig.P("C1", "N")
    layout = GRIPPER_LAYOUTS["N"]
    centre = rig.to_frame("N", np.zeros((1, 3)))[0]
    jaw = draw_jaw(layout, np.random.default_rng(5))
    pattern = DotPattern(layout, centre, np.eye(3)[:2], jaw=jaw)
    quiet = ImageStyle(blur_px=0.6, read_noise_dn=0.0, gain_dn=0.0)
    image = render_image(rig.image_size, P, [pattern], np.random.default_rng(0), style=quiet)
    bright = (image > 25) & (image < 100)
    # A body of jaw grey (40-80 DN, with its texture), cut by the image border.
    assert bright.sum() > 2000
    border = np.r_[bright[0], bright[-1], bright[:, 0], bright[:, -1]]
    assert border.any()
    assert 30 < np.median(image[bright]) < 90
    # Dots cover the jaw: their centres are as bright as without it.
    u, v = np.rint(project(P, pattern.dots_um)).astype(int).T
    assert np.all(image[v, u] > 0.9 * quiet.peak_dn)


def test_lighting_gain_and_gradient():
    size = (80, 60)
    light = Lighting(background_dn=5, gradient_dn=20, vignetting=0.3, centre_px=(40, 30))
    stray = light.additive(size)
    gain = light.gain(size)
    assert stray is not None and gain is not None
    assert stray.min() == pytest.approx(5) and stray.max() == pytest.approx(25)
    assert gain[30, 40] == pytest.approx(1.0) and gain.min() == pytest.approx(0.7, abs=1e-3)
    assert Lighting().additive(size) is None and Lighting().gain(size) is None


def test_cluttered_sequence_with_flat_field_frames(tmp_path):
    clutter = SceneClutter(jaws=True, other_grippers=1, holder_edge=True, dust=5)
    style = ImageStyle(blur_px=0.6, read_noise_dn=2.0, gradient_dn=10.0, vignetting=0.3)
    out = synth_calibration(
        tmp_path / "seq", seed=2, scale=0.3, style=style, clutter=clutter, flat_field=True
    )
    sequence = read_sequence(out)
    assert sequence.flat_field is not None and set(sequence.flat_field) == set(CAMERAS)
    flat = cv2.imread(str(sequence.flat_field["C1"].flat), cv2.IMREAD_UNCHANGED)
    # The flat carries the vignetting: darker at the corners than at the centre.
    h, w = flat.shape
    assert flat[h // 2, w // 2] > 190 and flat[0, 0] < 0.85 * flat[h // 2, w // 2]
    image = cv2.imread(
        str(sequence.manipulators["S"].positions[3].images["C2"]), cv2.IMREAD_UNCHANGED
    )
    assert np.median(image) > 2  # stray light and jaws: no longer a black frame
    doc = json.loads(out.read_text())
    assert doc["synth"]["clutter"]["jaws"] is True and doc["synth"]["style"]["vignetting"] == 0.3
    # Calibrated through the flat field: a few images may lose their grid to the clutter.
    report = calibrate_sequence(out, workers=1)
    assert len(report.rejections) < 0.15 * report.n_images
    assert all(m.rms_px < 0.2 for m in report.matrices)
