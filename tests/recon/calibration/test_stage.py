"""Circle and stage-axis fits, and t_c, on hand-checkable and synthetic points."""

import numpy as np
import pytest

from recon.calibration.stage import fit_circle_3d, fit_stage_axis, measure_t_c
from recon.errors import InputError


def _rotation(axis, angle):
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def test_circle_in_the_xy_plane():
    # A point at (3, 0, 5) turned counter-clockwise about the z axis through (1, 0, 5).
    angles = np.deg2rad([0, 90, 180, 270])
    points = np.array([[3, 0, 5], [1, 2, 5], [-1, 0, 5], [1, -2, 5]], float)
    c = fit_circle_3d(points, angles)
    np.testing.assert_allclose(c.centre_um, [1, 0, 5], atol=1e-12)
    np.testing.assert_allclose(c.normal, [0, 0, 1], atol=1e-12)
    assert c.radius_um == pytest.approx(2.0)
    assert c.rms_um < 1e-12
    # Clockwise turns flip the normal.
    assert fit_circle_3d(points[::-1], angles).normal[2] == pytest.approx(-1.0)


def test_stage_axis_from_noisy_turned_target():
    rng = np.random.default_rng(5)
    axis_point = np.array([4200.0, 3100.0, 1800.0])
    axis_dir = np.array([0.004, -0.003, 1.0]) / np.linalg.norm([0.004, -0.003, 1.0])
    e1 = np.cross(axis_dir, [0, 1, 0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis_dir, e1)
    grid = np.stack(np.meshgrid(np.arange(-3, 4), np.arange(-3, 4)), -1).reshape(-1, 2) * 400.0
    target = axis_point + (grid + np.array([40.0, -25.0])) @ np.stack([e1, e2])
    angles = np.deg2rad([0, 60, 120, 180, 240, 300])
    turned = np.stack(
        [axis_point + (target - axis_point) @ _rotation(axis_dir, a).T for a in angles]
    )
    fit = fit_stage_axis(turned + rng.normal(0, 0.3, turned.shape), angles)
    assert np.linalg.norm(fit.point_um - axis_point) < 0.5
    assert np.degrees(np.arccos(fit.direction @ axis_dir)) < 0.01
    assert 0.1 < fit.rms_um < 0.5
    # The point nearest the axis (40 µm, 25 µm off) is left out of the fit.
    assert len(fit.circles) == 48


def test_stage_axis_needs_spread_angles():
    points = np.zeros((3, 4, 3))
    with pytest.raises(InputError, match="3 angles"):
        fit_stage_axis(points, np.deg2rad([0, 5, 10]))


def test_t_c_of_a_pure_translation_and_of_an_affine_field():
    rng = np.random.default_rng(6)
    m1 = rng.uniform(0, 2000, (40, 2))
    np.testing.assert_allclose(measure_t_c(m1, m1 - [52.0, -3.0]), [52.0, -3.0], atol=1e-9)
    # The translation grows across the field: t_c is its mean over the field given.
    A = np.array([[0.01, 0.002], [-0.003, 0.005]])
    m2 = m1 - [52.0, -3.0] - (m1 - 1000.0) @ A.T
    field = np.array([[900.0, 1000.0], [1100.0, 1200.0]])
    want = [52.0, -3.0] + (field.mean(axis=0) - 1000.0) @ A.T
    np.testing.assert_allclose(measure_t_c(m1, m2, field), want, atol=1e-9)


def test_points_missing_at_some_angles_keep_their_circles():
    # The target of the test above, each point hidden at one or two of the six angles (NaN),
    # a few at four: those seen at four angles or more still give the axis; the rest are out.
    rng = np.random.default_rng(6)
    axis_point = np.array([4200.0, 3100.0, 1800.0])
    axis_dir = np.array([0.004, -0.003, 1.0]) / np.linalg.norm([0.004, -0.003, 1.0])
    e1 = np.cross(axis_dir, [0, 1, 0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis_dir, e1)
    grid = np.stack(np.meshgrid(np.arange(-3, 4), np.arange(-3, 4)), -1).reshape(-1, 2) * 400.0
    target = axis_point + (grid + np.array([40.0, -25.0])) @ np.stack([e1, e2])
    angles = np.deg2rad([0, 60, 120, 180, 240, 300])
    turned = np.stack(
        [axis_point + (target - axis_point) @ _rotation(axis_dir, a).T for a in angles]
    )
    noisy = turned + rng.normal(0, 0.3, turned.shape)
    for k in range(turned.shape[1]):
        hidden = rng.choice(6, size=4 if k % 10 == 3 else 1 + k % 2, replace=False)
        noisy[hidden, k] = np.nan
    fit = fit_stage_axis(noisy, angles)
    assert np.linalg.norm(fit.point_um - axis_point) < 0.5
    assert np.degrees(np.arccos(fit.direction @ axis_dir)) < 0.01
    # 49 points: 5 seen at only two angles, the one nearest the axis too close to it.
    assert len(fit.circles) == 49 - 5 - 1
