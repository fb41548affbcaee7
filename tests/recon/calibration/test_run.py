"""The calibration against the truth of a full-resolution synthetic sequence (Section V figures)."""

import logging
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest

from recon.calibration.dlt import fit_camera_matrix
from recon.calibration.grid import GRIPPER_LAYOUTS, TARGET_LAYOUT, DetectorConfig, detect_grid
from recon.calibration.run import _detect_file, solve_calibration
from recon.camera import project, triangulate
from recon.errors import InputError
from recon.io.calib import CAMERAS
from recon.io.dataset import FlatFieldFrames
from recon.io.images import write_png
from recon.io.sequence import (
    CalibrationSequence,
    GridPosition,
    ManipulatorSequence,
    StageTurn,
    TargetSequence,
)
from workbench.synth.calibration_scene import (
    DotPattern,
    ImageStyle,
    plan_calibration,
    render_image,
)
from workbench.synth.rig import random_rig


def _solve_in_memory(rig, frames, *, scale, seed):
    """Render a plan's images in memory, detect their grids and solve (no files)."""
    truth = rig.calibration()
    truth = replace(truth, P={c: {f: truth.P[c][f] for f in frames} for c in CAMERAS})
    style = ImageStyle(blur_px=max(0.5, scale))
    rng = np.random.default_rng(seed)
    plan = plan_calibration(truth, rng, style=style)
    detections = {}

    def detect(name, frame, patterns, camera, layout):
        image = render_image(truth.image_size, truth.P[camera][frame], patterns, rng, style=style)
        detections[Path(name)] = detect_grid(image, layout)
        return Path(name)

    manipulators = {}
    for frame, patterns in plan.grids.items():
        positions = []
        for i, pattern in enumerate(patterns):
            images = {
                c: detect(f"{frame}/{c}_{i}", frame, [pattern], c, GRIPPER_LAYOUTS[frame])
                for c in CAMERAS
            }
            positions.append(GridPosition(plan.readings_um[frame][i], images))
        manipulators[frame] = ManipulatorSequence(frame, GRIPPER_LAYOUTS[frame], tuple(positions))
    turns = []
    for k, (angle, pattern) in enumerate(zip(plan.angles_rad, plan.target, strict=True)):
        images = {
            c: detect(f"target/{c}_{k}", plan.stage_frame, [pattern], c, TARGET_LAYOUT)
            for c in CAMERAS
        }
        turns.append(StageTurn(float(angle), images))
    sequence = CalibrationSequence(
        image_size=truth.image_size,
        manipulators=manipulators,
        target=TargetSequence(TARGET_LAYOUT, plan.stage_frame, turns[0].images, tuple(turns)),
    )
    return plan, sequence, detections, solve_calibration(sequence, detections)


def _held_out(rig, frame, rng, n=300):
    """Points through the working volume (not the calibration positions), in ``frame``."""
    stage = np.c_[rng.uniform(-1800, 1800, (n, 2)), rng.uniform(0, 1500, n)]
    return rig.to_frame(frame, stage)


@pytest.mark.slow
def test_full_resolution_matrices_t_c_and_stage_axis_against_the_truth():
    rig = random_rig(np.random.default_rng(2026))
    _, _, detections, report = _solve_in_memory(rig, ("N",), scale=1.0, seed=8)
    assert all(d.found for d in detections.values())
    solved = report.calibration
    rng = np.random.default_rng(9)
    X = _held_out(rig, "N", rng)
    for cam in CAMERAS:
        err = np.linalg.norm(project(solved.P[cam]["N"], X) - project(rig.P(cam, "N"), X), axis=1)
        assert np.sqrt(np.mean(err**2)) < 0.2
        assert np.sqrt(np.mean(err**2)) < 0.05  # what this renderer actually reaches
        assert solved.reprojection_rms_px[cam]["N"] < 0.2
    m1, m2 = project(rig.P("C1", "N"), X), project(rig.P("C2", "N"), X)
    P1, P2 = solved.camera_pair("N")
    assert np.linalg.norm(triangulate(P1, P2, m1, m2) - X, axis=1).max() < 1.0
    assert np.linalg.norm(solved.t_c_px - rig.t_c_px) < 0.5
    truth = rig.calibration().stage
    assert solved.stage is not None and truth is not None
    assert np.linalg.norm(solved.stage.point_um - truth.point_um) < 3.0
    assert np.degrees(np.arccos(solved.stage.direction @ truth.direction)) < 0.1


def test_coplanar_positions_are_refused_naming_the_frame():
    rig = random_rig(np.random.default_rng(5), scale=0.25)
    _, sequence, detections, _ = _solve_in_memory(rig, ("N",), scale=0.25, seed=1)
    m = sequence.manipulators["N"]
    flat = tuple(replace(p, reading_um=np.r_[p.reading_um[:2], 3000.0]) for p in m.positions)
    bad = replace(sequence, manipulators={"N": replace(m, positions=flat)})
    with pytest.raises(InputError, match="coplanar") as info:
        solve_calibration(bad, detections)
    assert info.value.key == "manipulators.N"


def test_reported_rms_matches_a_direct_fit():
    rig = random_rig(np.random.default_rng(6), scale=0.25)
    _, sequence, detections, report = _solve_in_memory(rig, ("N",), scale=0.25, seed=2)
    positions = sequence.manipulators["N"].positions
    X = np.array([p.reading_um for p in positions])
    m = np.array([detections[p.images["C1"]].origin_px for p in positions])
    sigma = np.array([detections[p.images["C1"]].origin_sigma_px for p in positions])
    fit = fit_camera_matrix(X, m, sigma_px=sigma)
    (row,) = [r for r in report.matrices if (r.camera, r.frame) == ("C1", "N")]
    assert row.rms_px == pytest.approx(fit.rms_px) and row.max_px == pytest.approx(fit.max_px)
    assert row.n_points == 32


def test_poor_readings_warn_above_0_2_px(caplog):
    rig = random_rig(np.random.default_rng(6), scale=0.25)
    _, sequence, detections, _ = _solve_in_memory(rig, ("N",), scale=0.25, seed=2)
    m = sequence.manipulators["N"]
    rng = np.random.default_rng(0)
    # 5 µm of reading noise is about half a pixel at this scale.
    noisy = tuple(replace(p, reading_um=p.reading_um + rng.normal(0, 5.0, 3)) for p in m.positions)
    bad = replace(sequence, manipulators={"N": replace(m, positions=noisy)})
    with caplog.at_level(logging.WARNING, logger="fiberbond.calibration"):
        report = solve_calibration(bad, detections)
    assert all(r.rms_px > 0.2 for r in report.matrices)
    assert caplog.text.count("exceeds 0.200 px") == 2


def test_calibration_images_are_flat_field_corrected_before_the_grid_is_found(tmp_path):
    rig = random_rig(np.random.default_rng(12), scale=0.5)
    P = rig.P("C1", "N")
    layout = GRIPPER_LAYOUTS["N"]
    pattern = DotPattern(layout, rig.to_frame("N", np.zeros((1, 3)))[0], np.eye(3)[:2])
    clean = render_image(rig.image_size, P, [pattern], np.random.default_rng(3))
    h, w = clean.shape
    vv, uu = np.mgrid[0:h, 0:w].astype(np.float64)
    # Light falling to an eighth across the field over an offset rising from 10 to 70 DN, and
    # the soft shadows of three specks of dust on the sensor's window, each halving the light
    # over a disc of 9 px radius that covers the edge of a dot (the origin among them): a
    # local surround cannot tell such a shadow from the dot's own edge, the flat can.
    shade = np.ones((h, w))
    for u, v in project(P, pattern.dots_um[[0, 5, 11]]) + np.array([6.0, 3.0]):
        shade[np.hypot(uu - u, vv - v) <= 9] -= 0.5
    gain = (0.12 + 0.88 * (1 - uu / w)) * cv2.GaussianBlur(shade, (0, 0), 2.0)
    dark = 10.0 + 60.0 * uu / w
    seen = np.clip(np.rint(clean * gain + dark), 0, 255).astype(np.uint8)
    flat = np.clip(np.rint(200.0 * gain + dark), 0, 254).astype(np.uint8)
    images = {"seen": seen, "clean": clean, "dark": np.rint(dark).astype(np.uint8), "flat": flat}
    paths = {name: write_png(tmp_path / f"{name}.png", im) for name, im in images.items()}
    frames = FlatFieldFrames(dark=paths["dark"], flat=paths["flat"])
    size = rig.image_size
    want = _detect_file((paths["clean"], layout, size, DetectorConfig(), None))
    got = _detect_file((paths["seen"], layout, size, DetectorConfig(), frames))
    assert want.reason is None and got.reason is None
    np.testing.assert_array_equal(got.index, want.index)
    assert np.abs(got.dots_px - want.dots_px).max() < 0.05  # measured 0.012
    assert np.linalg.norm(got.origin_px - want.origin_px) < 0.02  # measured 0.003
    # Uncorrected, the shadowed dots are found a pixel off (measured 1.0-1.4 px): the grid's
    # fit can only leave them out as lying off the others (corrected, every dot is used).
    raw = _detect_file((paths["seen"], layout, size, DetectorConfig(), None))
    shadowed = {tuple(ij) for ij in layout.index[[0, 5, 11]]}
    assert raw.found and shadowed <= {tuple(ij) for ij in raw.missing}
    assert len(got.missing) == 0 and len(got.index) == len(layout.index)
