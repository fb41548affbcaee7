"""Calibrate the platform from a dot-grid sequence (Section II.C) and write ``calib.json``."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from recon.calibration.dlt import DegenerateError, fit_camera_matrix
from recon.calibration.grid import DetectorConfig, GridDetection, GridLayout, detect_grid
from recon.calibration.stage import StageAxisFit, fit_stage_axis, measure_t_c
from recon.camera import pixel_size_um, project, triangulate
from recon.errors import InputError
from recon.io.calib import CAMERAS, Calibration, StageAxis, write_calib
from recon.io.config import config_to_dict
from recon.io.images import read_image
from recon.io.sequence import (
    CalibrationSequence,
    StageTurn,
    read_sequence,
)
from recon.parallel import process_pool

log = logging.getLogger("fiberbond.calibration")


@dataclass(frozen=True)
class CalibrateConfig:
    """Settings of the calibrate stage."""

    threshold_sigma: float = 8.0
    """Dot threshold above the background, in background noise standard deviations."""
    min_threshold_dn: float = 12.0
    """Smallest dot threshold above the background, grey levels (DN)."""
    origin_area_ratio: float = 1.8
    """A dot this many times the median dot area is the grid's origin mark."""
    warn_rms_px: float = 0.2
    """Warn when a camera matrix's RMS reprojection error exceeds this, px (Section V)."""
    min_axis_radius_um: float = 200.0
    """Target points nearer the stage axis than this are left out of the axis fit, µm."""
    t_c_field_fraction: float = 0.5
    """t_c is averaged over a square this fraction of the image width, centred on the axis."""

    @property
    def detector(self) -> DetectorConfig:
        """The dot detector's part of these settings."""
        return DetectorConfig(self.threshold_sigma, self.min_threshold_dn, self.origin_area_ratio)


@dataclass(frozen=True)
class MatrixReport:
    """Quality of one camera matrix: reprojection errors over its correspondences."""

    camera: str
    frame: str
    n_points: int
    rms_px: float
    max_px: float


@dataclass(frozen=True)
class Rejection:
    """An image whose grid was not used, and why."""

    image: Path
    reason: str
    detail: str


@dataclass(frozen=True)
class CalibrationReport:
    """The solved calibration with the quality figures behind it."""

    calibration: Calibration
    matrices: tuple[MatrixReport, ...]
    rejections: tuple[Rejection, ...]
    stage_fit: StageAxisFit | None
    n_images: int


def calibrate_sequence(
    sequence_dir: str | Path, *, config: CalibrateConfig | None = None, workers: int = 1
) -> CalibrationReport:
    """Detect every grid of a sequence and solve the calibration (nothing is written).

    Parameters
    ----------
    sequence_dir : folder holding ``sequence.json``, or the file itself.
    config : stage settings.
    workers : processes detecting grids in parallel.
    """
    config = config or CalibrateConfig()
    sequence = read_sequence(sequence_dir)
    jobs: dict[Path, GridLayout] = {}
    for m in sequence.manipulators.values():
        for p in m.positions:
            jobs.update({path: m.layout for path in p.images.values()})
    t = sequence.target
    jobs.update({path: t.layout for path in t.pair.values()})
    for turn in t.turns:
        jobs.update({path: t.layout for path in turn.images.values()})
    args = [(path, layout, sequence.image_size, config.detector) for path, layout in jobs.items()]
    if workers > 1:
        with process_pool(workers) as pool:
            found = list(pool.map(_detect_file, args, chunksize=4))
    else:
        found = [_detect_file(a) for a in args]
    return solve_calibration(sequence, dict(zip(jobs, found, strict=True)), config=config)


def solve_calibration(
    sequence: CalibrationSequence,
    detections: dict[Path, GridDetection],
    *,
    config: CalibrateConfig | None = None,
) -> CalibrationReport:
    """Solve camera matrices, stage axis and t_c from the grids detected in a sequence.

    Each camera matrix comes from the grid origins in that camera's images and the sensor
    readings (Eq. 1), by normalised DLT refined by LM. The stage axis comes from the target's
    dots triangulated (Eq. 4) at each stage turn, t_c from the target pair.

    Parameters
    ----------
    sequence : the sequence read from ``sequence.json``.
    detections : the grid detected in every image the sequence lists, by path.
    config : stage settings.
    """
    config = config or CalibrateConfig()
    source = sequence.source
    rejections = [
        Rejection(path, d.reason, d.detail)
        for path, d in detections.items()
        if d.reason is not None
    ]
    for r in rejections:
        log.warning("%s: grid rejected (%s: %s)", r.image, r.reason, r.detail)
    P: dict[str, dict[str, np.ndarray]] = {c: {} for c in CAMERAS}
    rms: dict[str, dict[str, float]] = {c: {} for c in CAMERAS}
    reports = []
    for frame, m in sequence.manipulators.items():
        for cam in CAMERAS:
            used = [(p.reading_um, detections[p.images[cam]]) for p in m.positions]
            used = [(x, d.origin_px) for x, d in used if d.found]
            points = np.array([x for x, _ in used]).reshape(-1, 3)
            pixels = np.array([px for _, px in used]).reshape(-1, 2)
            try:
                fit = fit_camera_matrix(points, pixels)
            except DegenerateError as exc:
                raise InputError(
                    source, f"camera {cam}: {exc.detail}", key=f"manipulators.{frame}"
                ) from None
            if fit.rms_px > config.warn_rms_px:
                log.warning(
                    "camera %s frame %s: RMS reprojection error %.3f px exceeds %.3f px",
                    cam,
                    frame,
                    fit.rms_px,
                    config.warn_rms_px,
                )
            P[cam][frame] = fit.P
            rms[cam][frame] = fit.rms_px
            reports.append(MatrixReport(cam, frame, fit.n_points, fit.rms_px, fit.max_px))
    target = sequence.target
    if target.frame not in sequence.manipulators:
        raise InputError(
            source, "no manipulator of this sequence calibrates that frame", key="target.frame"
        )
    P1, P2 = P["C1"][target.frame], P["C2"][target.frame]
    stage_fit = None
    if target.turns:
        stage_fit = _stage_axis(target.turns, detections, P1, P2, config, source)
    pair = [detections[target.pair[c]] for c in CAMERAS]
    for cam, d in zip(CAMERAS, pair, strict=True):
        if not d.found:
            raise InputError(
                source,
                f"target not found in the {cam} image ({d.reason}: {d.detail})",
                key=f"target.pair.{cam}",
            )
    m1, m2 = _common_dots(pair[0], pair[1])
    field = None
    if stage_fit is not None:
        field = project(P1, _central_field(P1, stage_fit, sequence.image_size, config))
    t_c = measure_t_c(m1, m2, field)
    calibration = Calibration(
        image_size=sequence.image_size,
        P=P,
        t_c_px=t_c,
        reprojection_rms_px=rms,
        stage=None
        if stage_fit is None
        else StageAxis(target.frame, stage_fit.point_um, stage_fit.direction),
        tool_offsets_um=dict(sequence.tool_offsets_um),
        zoom=sequence.zoom,
        extra={
            "calibration_report": {
                "reprojection_max_px": {
                    c: {r.frame: r.max_px for r in reports if r.camera == c} for c in CAMERAS
                },
                "points_used": {
                    c: {r.frame: r.n_points for r in reports if r.camera == c} for c in CAMERAS
                },
                "rejected_images": [
                    {"image": _relative(r.image, source), "reason": r.reason} for r in rejections
                ],
                "stage_axis_rms_um": None if stage_fit is None else stage_fit.rms_um,
                "config": config_to_dict(config),
            }
        },
    )
    return CalibrationReport(
        calibration=calibration,
        matrices=tuple(reports),
        rejections=tuple(rejections),
        stage_fit=stage_fit,
        n_images=len(detections),
    )


def calibrate(
    sequence_dir: str | Path,
    out: str | Path,
    *,
    config: CalibrateConfig | None = None,
    workers: int = 1,
) -> tuple[Path, CalibrationReport]:
    """Calibrate from a sequence and write ``calib.json`` to ``out``; return its path and report."""
    report = calibrate_sequence(sequence_dir, config=config, workers=workers)
    return write_calib(out, report.calibration), report


def _detect_file(args: tuple[Path, GridLayout, tuple[int, int], DetectorConfig]) -> GridDetection:
    path, layout, size, config = args
    return detect_grid(read_image(path, size=size), layout, config=config)


def _common_dots(d1: GridDetection, d2: GridDetection) -> tuple[np.ndarray, np.ndarray]:
    """The centres of the dots both detections hold, in the same order."""
    k2 = {tuple(ij): k for k, ij in enumerate(d2.index)}
    pairs = [(k, k2[tuple(ij)]) for k, ij in enumerate(d1.index) if tuple(ij) in k2]
    i1, i2 = np.array(pairs, dtype=np.int64).reshape(-1, 2).T
    return d1.dots_px[i1], d2.dots_px[i2]


def _stage_axis(
    turns: tuple[StageTurn, ...],
    detections: dict[Path, GridDetection],
    P1: np.ndarray,
    P2: np.ndarray,
    config: CalibrateConfig,
    source: Path | None,
) -> StageAxisFit | None:
    """Triangulate the target's dots at every turn seen in both views and fit the axis."""
    seen = [
        (t.angle_rad, detections[t.images["C1"]], detections[t.images["C2"]])
        for t in turns
        if detections[t.images["C1"]].found and detections[t.images["C2"]].found
    ]
    if len(seen) < 3:
        log.warning("the target was found at only %d stage turns; no stage axis", len(seen))
        return None
    # Dots found in both views at every turn, so each one gives a full circle.
    common = set.intersection(
        *({tuple(ij) for ij in d.index} for _, d1, d2 in seen for d in (d1, d2))
    )
    keys = sorted(common)
    points = []
    for _, d1, d2 in seen:
        m = []
        for d in (d1, d2):
            lookup = {tuple(ij): k for k, ij in enumerate(d.index)}
            m.append(d.dots_px[[lookup[k] for k in keys]])
        points.append(triangulate(P1, P2, m[0], m[1]))
    angles = np.array([a for a, _, _ in seen])
    try:
        return fit_stage_axis(np.stack(points), angles, min_radius_um=config.min_axis_radius_um)
    except InputError as exc:
        raise InputError(source, exc.detail, key="target.turns") from None


def _central_field(
    P1: np.ndarray, stage: StageAxisFit, size: tuple[int, int], config: CalibrateConfig
) -> np.ndarray:
    """5x5 sample-plane points on a square about the stage axis that t_c stands for, (25, 3)."""
    d = stage.direction
    e1 = np.cross(d, [0.0, 1.0, 0.0] if abs(d[1]) < 0.9 else [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d, e1)
    half_um = config.t_c_field_fraction / 2 * size[0] * pixel_size_um(P1, stage.point_um, d)
    s = np.linspace(-half_um, half_um, 5)
    xx, yy = (g.ravel() for g in np.meshgrid(s, s))
    return stage.point_um + np.outer(xx, e1) + np.outer(yy, e2)


def _relative(path: Path, source: Path | None) -> str:
    if source is None:
        return str(path)
    try:
        return path.relative_to(source.parent).as_posix()
    except ValueError:
        return str(path)
