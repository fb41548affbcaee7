"""Frame transfer (Eqs. 10-11) against the rig's true rigid transforms, exact and noisy."""

import dataclasses

import numpy as np
import pytest

from grasp.transfer import gripper_targets, transfer_points
from recon.camera import project, triangulate
from recon.errors import FormatError
from recon.io.calib import CAMERAS, FRAMES
from workbench.synth.rig import random_rig


@pytest.fixture(scope="module")
def rig():
    return random_rig(np.random.default_rng(21))


def _stage_points(rng, count):
    return np.c_[rng.uniform(-1500, 1500, (count, 2)), rng.uniform(0, 60, count)]


def test_transfer_matches_the_rigid_transforms_on_exact_calibration(rig):
    calib = rig.calibration()
    stage = _stage_points(np.random.default_rng(1), 100)
    for src in FRAMES:
        for dst in FRAMES:
            got = transfer_points(calib, rig.to_frame(src, stage), src, dst)
            np.testing.assert_allclose(got, rig.to_frame(dst, stage), atol=1e-6)


def _dlt(points_um: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """Normalised DLT camera matrix, as a calibration run estimates it."""
    centre, m_centre = points_um.mean(0), pixels.mean(0)
    s = np.sqrt(2) / np.linalg.norm(points_um - centre, axis=1).mean()
    t = np.sqrt(2) / np.linalg.norm(pixels - m_centre, axis=1).mean()
    X, m = (points_um - centre) * s, (pixels - m_centre) * t
    rows = []
    for (x, y, z), (u, v) in zip(X, m, strict=True):
        rows.append([x, y, z, 1, 0, 0, 0, 0, -u * x, -u * y, -u * z, -u])
        rows.append([0, 0, 0, 0, x, y, z, 1, -v * x, -v * y, -v * z, -v])
    P = np.linalg.svd(np.array(rows))[2][-1].reshape(3, 4)
    T = np.diag([s, s, s, 1.0])
    T[:3, 3] = -s * centre
    H = np.array([[t, 0, -t * m_centre[0]], [0, t, -t * m_centre[1]], [0, 0, 1]])
    return np.linalg.inv(H) @ P @ T


def test_transfer_error_on_a_noisy_calibration_is_the_triangulation_error(rig):
    # Calibrate every matrix from 32 positions with 0.1 px of detection noise (paper: < 0.2).
    rng = np.random.default_rng(2)
    P = {c: {} for c in CAMERAS}
    for c in CAMERAS:
        for f in FRAMES:
            X = rig.to_frame(f, np.c_[rng.uniform(-2000, 2000, (32, 2)), rng.uniform(0, 400, 32)])
            P[c][f] = _dlt(X, project(rig.P(c, f), X) + rng.normal(0, 0.1, (32, 2)))
    noisy = dataclasses.replace(rig.calibration(), P=P)
    stage = _stage_points(rng, 200)
    truth_n = rig.to_frame("N", stage)
    m1, m2 = project(rig.P("C1", "N"), truth_n), project(rig.P("C2", "N"), truth_n)
    reconstructed = triangulate(P["C1"]["N"], P["C2"]["N"], m1, m2)
    assert np.linalg.norm(reconstructed - truth_n, axis=1).max() > 0.1  # the noise shows
    for dst in ("S", "W"):
        truth = rig.to_frame(dst, stage)
        got = transfer_points(noisy, reconstructed, "N", dst)
        # Triangulating the true pixels directly in the gripper's frame errs this much.
        direct = triangulate(
            P["C1"][dst],
            P["C2"][dst],
            project(rig.P("C1", dst), truth),
            project(rig.P("C2", dst), truth),
        )
        # One point at a time (as gripper targets go) gives the same answer as a batch.
        one_by_one = np.vstack(
            [transfer_points(noisy, p[None], "N", dst) for p in reconstructed[:20]]
        )
        np.testing.assert_allclose(one_by_one, got[:20], atol=1e-6)
        error = np.linalg.norm(got - truth, axis=1)
        tri_error = np.linalg.norm(direct - truth, axis=1)
        assert np.all(error <= tri_error + 0.05)
        assert np.median(error) < 1.0


def test_targets_subtract_the_tool_offset_and_go_to_their_grippers(rig):
    calib = rig.calibration()
    stage = np.array([[0.0, 600.0, 20.0], [0.0, -600.0, 20.0], [-500.0, 0.0, 20.0]])
    in_n = rig.to_frame("N", stage)
    targets = gripper_targets(calib, "N", in_n[:2], in_n[2])
    assert set(targets) == {"N", "S", "W"}
    for frame, index in (("N", 0), ("S", 1), ("W", 2)):
        jaw = rig.to_frame(frame, stage[index : index + 1])[0]
        np.testing.assert_allclose(targets[frame] + rig.tool_offsets_um[frame], jaw, atol=1e-6)


def test_targets_only_for_frames_the_calibration_has(rig):
    calib = rig.calibration()
    partial = dataclasses.replace(calib, P={c: {"N": calib.P[c]["N"]} for c in CAMERAS})
    points = rig.to_frame("N", np.array([[0.0, 600.0, 0], [0.0, -600.0, 0], [-500.0, 0.0, 0]]))
    assert set(gripper_targets(partial, "N", points[:2], points[2])) == {"N"}
    with pytest.raises(FormatError, match="'W'"):
        transfer_points(partial, points, "N", "W")
