"""The pipeline's calibration check ``calibration_check.json`` (``fiberbond-calibration-check/1``):
a solved calibration against a reference one on held-out points."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from recon.calibration.compare import CalibrationComparison, FrameComparison
from recon.io.calib import CAMERAS, FRAMES
from recon.io.jsonfile import Doc, write_json

FORMAT = "fiberbond-calibration-check"
MAJOR = 1
_KNOWN = {
    "format", "solved", "reference", "frames", "t_c_error_px", "axis_point_error_um",
    "axis_angle_error_deg",
}  # fmt: skip


@dataclass(frozen=True)
class CalibrationCheck:
    """Which calibrations were compared, and how far apart they are."""

    solved: Path
    reference: Path
    comparison: CalibrationComparison
    extra: dict[str, Any] = field(default_factory=dict)  # unknown keys (e.g. provenance)


def write_calibration_check(path: str | Path, check: CalibrationCheck) -> Path:
    """Write ``check`` as ``calibration_check.json`` atomically."""
    c = check.comparison
    return write_json(
        path,
        {
            **check.extra,
            "format": f"{FORMAT}/{MAJOR}",
            "solved": str(check.solved),
            "reference": str(check.reference),
            "frames": [
                {
                    "frame": f.frame,
                    "reprojection_rms_px": f.reprojection_rms_px,
                    "triangulation_rms_um": f.triangulation_rms_um,
                    "triangulation_max_um": f.triangulation_max_um,
                }
                for f in c.frames
            ],
            "t_c_error_px": c.t_c_error_px,
            "axis_point_error_um": c.axis_point_error_um,
            "axis_angle_error_deg": c.axis_angle_error_deg,
        },
    )


def read_calibration_check(path: str | Path) -> CalibrationCheck:
    """Read and validate ``calibration_check.json``; `FormatError` naming the key on any fault."""
    doc = Doc.load(path, FORMAT, MAJOR)
    frames = []
    for entry in doc.docs("frames"):
        rms = entry.sub("reprojection_rms_px")
        frames.append(
            FrameComparison(
                frame=entry.str("frame", choices=FRAMES),
                reprojection_rms_px={c: rms.number(c, min=0) for c in rms.names(CAMERAS)},
                triangulation_rms_um=entry.number("triangulation_rms_um", min=0),
                triangulation_max_um=entry.number("triangulation_max_um", min=0),
            )
        )
    axis = doc.has("axis_point_error_um")
    comparison = CalibrationComparison(
        frames=tuple(frames),
        t_c_error_px=doc.number("t_c_error_px", min=0),
        axis_point_error_um=doc.number("axis_point_error_um", min=0) if axis else None,
        axis_angle_error_deg=doc.number("axis_angle_error_deg", min=0) if axis else None,
    )
    return CalibrationCheck(
        solved=Path(doc.str("solved")),
        reference=Path(doc.str("reference")),
        comparison=comparison,
        extra=doc.extra(_KNOWN),
    )
