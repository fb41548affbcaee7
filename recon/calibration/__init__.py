"""Camera calibration from dot-grid sequences (seed paper, Section II.C)."""

from recon.calibration.dlt import CameraFit, DegenerateError, fit_camera_matrix, solve_dlt
from recon.calibration.grid import (
    GRIPPER_LAYOUTS,
    TARGET_LAYOUT,
    DetectorConfig,
    GridDetection,
    GridLayout,
    detect_grid,
)
from recon.calibration.run import (
    CalibrateConfig,
    CalibrationReport,
    MatrixReport,
    Rejection,
    calibrate,
    calibrate_sequence,
    solve_calibration,
)
from recon.calibration.stage import StageAxisFit, fit_stage_axis, measure_t_c

__all__ = [
    "GRIPPER_LAYOUTS",
    "TARGET_LAYOUT",
    "CalibrateConfig",
    "CalibrationReport",
    "CameraFit",
    "DegenerateError",
    "DetectorConfig",
    "GridDetection",
    "GridLayout",
    "MatrixReport",
    "Rejection",
    "StageAxisFit",
    "calibrate",
    "calibrate_sequence",
    "detect_grid",
    "fit_camera_matrix",
    "fit_stage_axis",
    "measure_t_c",
    "solve_calibration",
    "solve_dlt",
]
