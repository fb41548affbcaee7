"""``calibration_report.json``: what the grid detector saw in every image of a calibration run.

Written by ``fiberbond calibrate`` beside calib.json (docs/formats.md): per image whether its
grid was found (and the dots it found, the dots hidden), else why it was rejected, and the
bright blobs it ignored with why (cut by the border, wrong size, not round, off the lattice).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from recon.io.config import config_to_dict
from recon.io.jsonfile import relative_path, write_json

if TYPE_CHECKING:
    from recon.calibration.grid import GridDetection
    from recon.calibration.run import CalibrateConfig, CalibrationReport

FORMAT = "fiberbond-calibration-report/1"
REPORT_NAME = "calibration_report.json"


def write_report(
    path: str | Path,
    report: CalibrationReport,
    *,
    calib: Path | None = None,
    config: CalibrateConfig | None = None,
) -> Path:
    """Write the run's per-image detections and per-matrix figures to ``path`` atomically."""
    path = Path(path)
    base = path.parent

    def rel(p: Path) -> str:
        return relative_path(p, base)

    doc: dict[str, Any] = {
        "format": FORMAT,
        "sequence": None if report.source is None else rel(report.source),
        "calib": None if calib is None else rel(calib),
        "images": len(report.detections),
        "rejected": len(report.rejections),
        "matrices": [
            {
                "camera": m.camera,
                "frame": m.frame,
                "points": m.n_points,
                "rms_px": m.rms_px,
                "max_px": m.max_px,
            }
            for m in report.matrices
        ],
        "stage_axis_rms_um": None if report.stage_fit is None else report.stage_fit.rms_um,
        "detections": [
            _detection(rel(p), d) for p, d in sorted(report.detections.items(), key=str)
        ],
    }
    if config is not None:
        doc["config"] = config_to_dict(config)
    return write_json(path, doc)


def _detection(image: str, d: GridDetection) -> dict[str, Any]:
    entry: dict[str, Any] = {"image": image, "found": d.found}
    if d.found:
        entry["origin_px"] = d.origin_px
        entry["dots"] = len(d.index)
        entry["missing"] = d.missing
        entry["fit_rms_px"] = d.fit_rms_px
    else:
        entry["reason"] = d.reason
        entry["detail"] = d.detail
    entry["ignored_blobs"] = [
        {"centre_px": list(b.centre_px), "diameter_px": b.diameter_px, "reason": b.reason}
        for b in d.ignored
    ]
    return entry
