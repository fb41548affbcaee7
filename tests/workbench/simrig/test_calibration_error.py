"""The run's calibration: the true one solved again with the noise a real calibration has."""

from __future__ import annotations

import numpy as np
import pytest

from grasp.transfer import transfer_points
from workbench.simrig.session import (
    CalibrationError,
    calibration_error_figures,
    perturb_calibration,
)
from workbench.synth.rig import random_rig

NO_ERROR = CalibrationError(dot_px=0.0, sensor_um=0.0, axis_um=0.0, axis_mrad=0.0, tool_um=0.0)


@pytest.fixture(scope="module")
def calib():
    return random_rig(np.random.default_rng(31)).calibration()


def test_without_noise_the_calibration_is_solved_back_exactly(calib):
    again = perturb_calibration(calib, np.random.default_rng(0), NO_ERROR)
    figures = calibration_error_figures(again, calib)
    rms = [v for per_camera in figures["matrix_rms_px"].values() for v in per_camera.values()]
    assert len(rms) == 6 and max(rms) < 1e-3
    assert figures["axis_point_error_um"] == pytest.approx(0.0, abs=1e-6)
    assert max(figures["tool_offset_error_um"].values()) == 0.0
    # The refitted matrices map between frames as the true ones do (Eqs. 10-11).
    point = calib.stage.point_um[None] + [[300.0, -200.0, 40.0]]
    assert np.allclose(
        transfer_points(again, point, "N", "W"), transfer_points(calib, point, "N", "W"), atol=1e-3
    )


def test_the_default_error_is_what_a_real_calibration_leaves(calib):
    """Matrices 0.02-0.05 px RMS from the truth, the stage axis within tenths of a µm."""
    draws = [
        calibration_error_figures(
            perturb_calibration(calib, np.random.default_rng(seed), CalibrationError()), calib
        )
        for seed in range(6)
    ]
    rms = np.array([v for d in draws for c in d["matrix_rms_px"].values() for v in c.values()])
    assert 0.02 <= np.median(rms) <= 0.05
    assert rms.min() > 0.005 and rms.max() < 0.1
    axis = np.array([d["axis_point_error_um"] for d in draws])
    assert axis.max() < 0.5 and axis.mean() > 0.02
    tools = np.array([v for d in draws for v in d["tool_offset_error_um"].values()])
    assert 0.5 < np.median(tools) < 3.0
    # Depth through the stereo pair: triangulating the true pixels with the run's matrices.
    tri = np.array([v for d in draws for v in d["triangulation_rms_um"].values()])
    assert tri.max() < 2.0


def test_more_dot_noise_gives_proportionally_worse_matrices(calib):
    def median_rms(dot_px: float) -> float:
        error = CalibrationError(dot_px=dot_px, sensor_um=0.0)
        rms = [
            v
            for seed in range(4)
            for c in calibration_error_figures(
                perturb_calibration(calib, np.random.default_rng(seed), error), calib
            )["matrix_rms_px"].values()
            for v in c.values()
        ]
        return float(np.median(rms))

    low, high = median_rms(0.05), median_rms(0.2)
    assert high / low == pytest.approx(4.0, rel=0.15)
