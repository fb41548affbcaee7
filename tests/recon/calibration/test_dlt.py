"""Normalised DLT and its refinement against exact camera matrices of a synthetic rig."""

import logging

import numpy as np
import pytest

from recon.calibration.dlt import (
    DegenerateError,
    fit_camera_matrix,
    refine_camera_matrix,
    solve_dlt,
)
from recon.camera import project
from workbench.synth.rig import random_rig


@pytest.fixture(scope="module")
def rig():
    return random_rig(np.random.default_rng(21))


def _volume(rig, frame, n, rng):
    """n points spread through the working volume (x, y across the field, z 0-1500 µm)."""
    stage = np.c_[rng.uniform(-1800, 1800, (n, 2)), rng.uniform(0, 1500, n)]
    return rig.to_frame(frame, stage)


@pytest.mark.parametrize("frame", ["N", "S", "W"])
def test_exact_correspondences_give_the_exact_matrix(rig, frame):
    rng = np.random.default_rng(0)
    X = _volume(rig, frame, 32, rng)
    P_true = rig.P("C1", frame)
    P = solve_dlt(X, project(P_true, X))
    held_out = _volume(rig, frame, 100, rng)
    np.testing.assert_allclose(project(P, held_out), project(P_true, held_out), atol=1e-4)


def test_refinement_lowers_the_reprojection_error_of_noisy_data(rig):
    rng = np.random.default_rng(1)
    X = _volume(rig, "N", 32, rng)
    P_true = rig.P("C2", "N")
    m = project(P_true, X) + rng.normal(0, 0.05, (32, 2))
    P_dlt = solve_dlt(X, m)
    P_lm = refine_camera_matrix(P_dlt, X, m)

    def rms(P):
        return np.sqrt(np.mean(np.sum((project(P, X) - m) ** 2, axis=1)))

    assert rms(P_lm) <= rms(P_dlt) + 1e-9
    # 32 points, 11 unknowns: the residual RMS is about sqrt(1 - 11/32) of the noise's 0.07 px.
    assert 0.03 < rms(P_lm) < 0.08
    held_out = _volume(rig, "N", 200, rng)
    err = np.linalg.norm(project(P_lm, held_out) - project(P_true, held_out), axis=1)
    assert np.sqrt(np.mean(err**2)) < 0.05


def test_fit_reports_rms_and_worst_error(rig):
    rng = np.random.default_rng(2)
    X = _volume(rig, "W", 40, rng)
    m = project(rig.P("C1", "W"), X)
    m[7] += [0.3, -0.4]  # one 0.5 px outlier
    fit = fit_camera_matrix(X, m)
    assert fit.n_points == 40
    assert fit.max_px == pytest.approx(fit.residuals_px.max())
    assert fit.rms_px == pytest.approx(np.sqrt(np.mean(fit.residuals_px**2)))
    assert np.argmax(fit.residuals_px) == 7
    assert 0.2 < fit.max_px < 0.5


def test_coplanar_points_are_refused(rig):
    rng = np.random.default_rng(3)
    stage = np.c_[rng.uniform(-1800, 1800, (32, 2)), np.full(32, 500.0)]
    X = rig.to_frame("N", stage) + rng.normal(0, 0.07, (32, 3))  # sensor noise does not help
    with pytest.raises(DegenerateError, match="coplanar"):
        solve_dlt(X, project(rig.P("C1", "N"), X))


def test_collinear_points_are_refused(rig):
    t = np.linspace(0, 1000, 10)[:, None]
    X = np.array([100.0, 200.0, 300.0]) + t * np.array([1.0, 2.0, 0.5])
    with pytest.raises(DegenerateError, match="coplanar or collinear"):
        fit_camera_matrix(X, project(rig.P("C1", "N"), X))


def test_fewer_than_six_points_are_refused_and_fewer_than_28_warned(rig, caplog):
    rng = np.random.default_rng(4)
    X = _volume(rig, "N", 12, rng)
    m = project(rig.P("C1", "N"), X)
    with pytest.raises(DegenerateError, match="at least 6"):
        fit_camera_matrix(X[:5], m[:5])
    with caplog.at_level(logging.WARNING, logger="fiberbond.calibration.dlt"):
        fit = fit_camera_matrix(X, m)
    assert "28 are recommended" in caplog.text
    assert fit.rms_px < 1e-4


def test_weights_by_the_pixels_standard_errors_keep_noisy_points_from_pulling(rig):
    # A quarter of the points ten times noisier (grids with the mark hidden, or dusty):
    # weighing by their standard errors brings the matrix nearer the truth, in most draws.
    P_true = rig.P("C1", "S")
    wins, errors = 0, {"plain": [], "weighted": []}
    for seed in range(10):
        rng = np.random.default_rng(100 + seed)
        X = _volume(rig, "S", 32, rng)
        sigma = np.where(np.arange(32) < 8, 0.3, 0.03)
        m = project(P_true, X) + rng.normal(0, 1, (32, 2)) * sigma[:, None]
        held_out = _volume(rig, "S", 200, rng)
        for name, s in (("plain", None), ("weighted", sigma)):
            P = fit_camera_matrix(X, m, sigma_px=s).P
            err = np.linalg.norm(project(P, held_out) - project(P_true, held_out), axis=1)
            errors[name].append(np.sqrt(np.mean(err**2)))
        wins += errors["weighted"][-1] < errors["plain"][-1]
    assert wins >= 8
    # Eight 0.3 px points among 24 of 0.03 px: the weighted fit is set by the good ones.
    assert np.mean(errors["weighted"]) < 0.5 * np.mean(errors["plain"])
    assert np.mean(errors["weighted"]) < 0.04


def test_bad_standard_errors_are_refused(rig):
    rng = np.random.default_rng(3)
    X = _volume(rig, "N", 12, rng)
    m = project(rig.P("C1", "N"), X)
    for bad in (np.ones(11), np.r_[np.ones(11), 0.0], np.r_[np.ones(11), np.nan]):
        with pytest.raises(ValueError, match="positive finite pixel standard errors"):
            fit_camera_matrix(X, m, sigma_px=bad)
