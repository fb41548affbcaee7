"""``calibration_report.json``: what the grid detector saw in every image of a calibration run.

Written by ``fiberbond calibrate`` and the pipeline's calibration stage beside calib.json
(docs/formats.md): per image whether its grid was found (and the dots it found, the dots
hidden), else why it was rejected, and the bright blobs it ignored with why (cut by the border,
wrong size, not round, off the lattice). `read_report` reads it back, checked.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from recon.io.calib import CAMERAS, FRAMES
from recon.io.config import config_to_dict
from recon.io.jsonfile import Doc, relative_path, write_json

if TYPE_CHECKING:
    from recon.calibration.grid import GridDetection
    from recon.calibration.run import CalibrateConfig, CalibrationReport

FORMAT = "fiberbond-calibration-report"
MAJOR = 1
REPORT_NAME = "calibration_report.json"
#: Why a grid was rejected, and why a blob was ignored (recon.calibration.grid).
GRID_REASONS = ("no-dots", "out-of-view", "no-origin", "ambiguous", "layout")
BLOB_REASONS = ("border", "size", "shape", "off-lattice")
_KNOWN = {
    "format", "sequence", "calib", "images", "rejected", "matrices", "stage_axis_rms_um",
    "detections", "config",
}  # fmt: skip


@dataclass(frozen=True)
class ReportBlob:
    """A bright blob the detector set aside, and why (one of `BLOB_REASONS`)."""

    centre_px: tuple[float, float]
    diameter_px: float  # of the disc of the blob's area at half its contrast
    reason: str


@dataclass(frozen=True)
class ReportDetection:
    """One image's entry: its grid found (origin, dots, missing, fit) or rejected (why)."""

    image: Path  # resolved against the report's folder
    found: bool
    ignored_blobs: tuple[ReportBlob, ...]
    origin_px: np.ndarray | None = None  # (2,) [u, v]; None when rejected
    dots: int | None = None  # dots used; None when rejected
    missing: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=np.int64))
    """(M, 2) int grid indices of dots not seen inside the view."""
    fit_rms_px: float | None = None  # None when rejected
    reason: str | None = None  # one of `GRID_REASONS` when rejected
    detail: str | None = None  # the sentence saying why, when rejected


@dataclass(frozen=True)
class ReportMatrix:
    """One camera matrix's fit: correspondences used and reprojection errors."""

    camera: str
    frame: str
    points: int
    rms_px: float
    max_px: float


@dataclass(frozen=True)
class CalibrationReportFile:
    """``calibration_report.json`` as read: what the grid detector saw in every image."""

    sequence: Path | None  # the sequence.json solved, resolved against the report's folder
    calib: Path | None  # the calib.json written beside
    matrices: tuple[ReportMatrix, ...]
    stage_axis_rms_um: float | None
    detections: tuple[ReportDetection, ...]
    config: dict[str, Any] | None  # the calibrate settings used, as written
    extra: dict[str, Any] = field(default_factory=dict)  # unknown keys
    source: Path | None = None

    @property
    def rejected(self) -> tuple[ReportDetection, ...]:
        """The entries of images whose grid was rejected, in the file's order."""
        return tuple(d for d in self.detections if not d.found)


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
        "format": f"{FORMAT}/{MAJOR}",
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


def read_report(path: str | Path) -> CalibrationReportFile:
    """Read and validate ``calibration_report.json``; `FormatError` naming the key on any fault.

    Besides every field's type and range, the counts ``images`` and ``rejected`` must agree
    with ``detections``, and each detection holds the fields of a found or of a rejected grid.
    """
    doc = Doc.load(path, FORMAT, MAJOR)
    detections = tuple(_read_detection(d) for d in doc.docs("detections"))
    images = doc.integer("images", min=0)
    if images != len(detections):
        raise doc.error(f"says {images} images but 'detections' lists {len(detections)}", "images")
    rejected = doc.integer("rejected", min=0)
    lost = sum(not d.found for d in detections)
    if rejected != lost:
        raise doc.error(f"says {rejected} rejected but 'detections' holds {lost}", "rejected")
    matrices = tuple(
        ReportMatrix(
            camera=m.str("camera", choices=CAMERAS),
            frame=m.str("frame", choices=FRAMES),
            points=m.integer("points", min=0),
            rms_px=m.number("rms_px", min=0),
            max_px=m.number("max_px", min=0),
        )
        for m in doc.docs("matrices")
    )
    return CalibrationReportFile(
        sequence=_path_or_none(doc, "sequence"),
        calib=_path_or_none(doc, "calib"),
        matrices=matrices,
        stage_axis_rms_um=(
            doc.number("stage_axis_rms_um", min=0) if doc.has("stage_axis_rms_um") else None
        ),
        detections=detections,
        config=dict(doc.sub("config").value) if doc.has("config") else None,
        extra=doc.extra(_KNOWN),
        source=doc.path,
    )


def _path_or_none(doc: Doc, key: str) -> Path | None:
    return doc.folder / doc.str(key) if doc.has(key) else None


def _read_detection(d: Doc) -> ReportDetection:
    blobs = tuple(
        ReportBlob(
            centre_px=(float(c[0]), float(c[1])),
            diameter_px=b.number("diameter_px", min=0),
            reason=b.str("reason", choices=BLOB_REASONS),
        )
        for b in d.docs("ignored_blobs")
        for c in [b.array("centre_px", (2,))]
    )
    image = d.folder / d.str("image")
    if not d.bool("found"):
        return ReportDetection(
            image=image,
            found=False,
            ignored_blobs=blobs,
            reason=d.str("reason", choices=GRID_REASONS),
            detail=d.str("detail"),
        )
    missing = d.list("missing")
    return ReportDetection(
        image=image,
        found=True,
        ignored_blobs=blobs,
        origin_px=d.array("origin_px", (2,)),
        dots=d.integer("dots", min=1),
        missing=_indices(d, "missing") if missing else np.zeros((0, 2), dtype=np.int64),
        fit_rms_px=d.number("fit_rms_px", min=0),
    )


def _indices(d: Doc, key: str) -> np.ndarray:
    """The (M, 2) array of whole-number grid indices at ``key``."""
    values = d.array(key, (None, 2))
    if np.any(values != np.round(values)) or np.any(values < 0):
        raise d.error("expected grid indices [i, j] of whole numbers >= 0", key)
    return values.astype(np.int64)
