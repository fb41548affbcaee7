"""Calibrate the platform from a dot-grid sequence (Section II.C) and write ``calib.json``."""

from __future__ import annotations

import functools
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from recon.calibration.dlt import DegenerateError, fit_camera_matrix
from recon.calibration.grid import DetectorConfig, GridDetection, GridLayout, detect_grid
from recon.calibration.stage import StageAxisFit, fit_stage_axis, measure_t_c
from recon.camera import pixel_size_um, project, triangulate
from recon.errors import InputError
from recon.flatfield import FlatField, read_flat_field
from recon.io.calib import CAMERAS, Calibration, StageAxis, write_calib
from recon.io.calibration_report import REPORT_NAME, write_report
from recon.io.config import config_to_dict
from recon.io.dataset import FlatFieldFrames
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

    threshold_sigma: float = 6.0
    """Blob threshold above the local surround, in image noise standard deviations."""
    min_threshold_dn: float = 12.0
    """Smallest blob threshold above the local surround, grey levels (DN)."""
    size_tolerance: float = 0.25
    """Largest relative deviation of a blob's diameter from the dot's or the origin's."""
    min_fill: float = 0.78
    """Smallest share of its smallest enclosing circle a dot fills (a square fills 0.64)."""
    min_convexity: float = 0.9
    """Smallest ratio of a dot's area to that of its convex hull."""
    min_axis_ratio: float = 0.7
    """Smallest ratio of a dot's minor to major axis (second moments)."""
    max_missing_dots: int = 2
    """Dots of a layout that may always be hidden (by dust or a glint) inside the view; more
    while the dots seen still determine the grid (docs/calibration-sequence.md, step 4)."""
    dot_noise_floor_px: float = 0.03
    """Smallest standard deviation of a dot centre (per axis) assumed by the outlier test, px."""
    outlier_sigma: float = 3.7
    """Dots further off the homography of the others than this many standard deviations of
    the image's dot centres are left out of the grid's fit."""
    warn_rms_px: float = 0.2
    """Warn when a camera matrix's RMS reprojection error exceeds this, px (Section V)."""
    min_axis_radius_um: float = 200.0
    """Target points nearer the stage axis than this are left out of the axis fit, µm."""
    t_c_field_fraction: float = 0.5
    """t_c is averaged over a square this fraction of the image width, centred on the axis."""

    @property
    def detector(self) -> DetectorConfig:
        """The dot detector's part of these settings."""
        return DetectorConfig(
            threshold_sigma=self.threshold_sigma,
            min_threshold_dn=self.min_threshold_dn,
            size_tolerance=self.size_tolerance,
            min_fill=self.min_fill,
            min_convexity=self.min_convexity,
            min_axis_ratio=self.min_axis_ratio,
            max_missing_dots=self.max_missing_dots,
            dot_noise_floor_px=self.dot_noise_floor_px,
            outlier_sigma=self.outlier_sigma,
        )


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
    detections: dict[Path, GridDetection]  # every image's grid, by path
    source: Path | None = None  # the sequence.json solved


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
    jobs: dict[Path, tuple[GridLayout, str]] = {}  # image -> grid, camera
    for m in sequence.manipulators.values():
        for p in m.positions:
            jobs.update({path: (m.layout, cam) for cam, path in p.images.items()})
    t = sequence.target
    jobs.update({path: (t.layout, cam) for cam, path in t.pair.items()})
    for turn in t.turns:
        jobs.update({path: (t.layout, cam) for cam, path in turn.images.items()})
    flat = sequence.flat_field or {}
    args = [
        (path, layout, sequence.image_size, config.detector, flat.get(cam))
        for path, (layout, cam) in jobs.items()
    ]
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
    readings (Eq. 1), by normalised DLT refined by LM, each origin weighed by its standard
    error from its grid's fit (a grid with noisier dots, or with its mark hidden so that the
    origin is extrapolated, counts less). The sensor readings' own noise is not known to the
    sequence and is left out of the weights. The stage axis comes from the target's
    dots triangulated (Eq. 4) at each stage turn, t_c from the target pair (or, when its grid
    was rejected, the first turn found in both views). Rejected images are left out; the run
    fails only when a matrix has too few correspondences left, naming the rejected images.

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
            found = [(x, d) for x, d in used if d.found]
            points = np.array([x for x, _ in found]).reshape(-1, 3)
            pixels = np.array([d.origin_px for _, d in found]).reshape(-1, 2)
            sigma = np.array([d.origin_sigma_px for _, d in found])
            try:
                fit = fit_camera_matrix(points, pixels, sigma_px=sigma)
            except DegenerateError as exc:
                lost = [
                    f"{_relative(p.images[cam], source)} ({d.reason}: {d.detail})"
                    for p in m.positions
                    if not (d := detections[p.images[cam]]).found
                ]
                names = f"; rejected images: {', '.join(lost)}" if lost else ""
                raise InputError(
                    source, f"camera {cam}: {exc.detail}{names}", key=f"manipulators.{frame}"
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
    pair = _target_pair(target.pair, target.turns, detections, source)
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
        detections=dict(detections),
        source=source,
    )


def calibrate(
    sequence_dir: str | Path,
    out: str | Path,
    *,
    config: CalibrateConfig | None = None,
    workers: int = 1,
) -> tuple[Path, CalibrationReport]:
    """Calibrate from a sequence and write ``calib.json`` to ``out``; return its path and report.

    ``calibration_report.json`` (docs/formats.md), every image's detection with the blobs it
    ignored, is written beside ``calib.json``.
    """
    report = calibrate_sequence(sequence_dir, config=config, workers=workers)
    path = write_calib(out, report.calibration)
    write_report(Path(path).parent / REPORT_NAME, report, calib=Path(path), config=config)
    return path, report


def _detect_file(
    args: tuple[Path, GridLayout, tuple[int, int], DetectorConfig, FlatFieldFrames | None],
) -> GridDetection:
    path, layout, size, config, flat = args
    image = read_image(path, size=size)
    if flat is not None:
        image = _flat_field(flat.dark, flat.flat, size).correct(image, path=path)
    return detect_grid(image, layout, config=config)


@functools.lru_cache(maxsize=2)
def _flat_field(dark: Path, flat: Path, size: tuple[int, int]) -> FlatField:
    """A camera's correction, read once per process (every image of it uses the same)."""
    return read_flat_field(dark, flat, size=size)


def _target_pair(
    pair: dict[str, Path],
    turns: tuple[StageTurn, ...],
    detections: dict[Path, GridDetection],
    source: Path | None,
) -> tuple[GridDetection, GridDetection]:
    """The target's grids in both views: the pair's, else the first turn found in both."""
    for images in [pair, *(t.images for t in turns)]:
        d1, d2 = detections[images["C1"]], detections[images["C2"]]
        if d1.found and d2.found:
            if images is not pair:
                log.warning("target pair rejected; t_c measured at a stage turn instead")
            return d1, d2
    lost = [
        f"{_relative(path, source)} ({d.reason}: {d.detail})"
        for path in pair.values()
        if not (d := detections[path]).found
    ]
    raise InputError(
        source,
        f"the target is found in both views in no image pair; rejected: {', '.join(lost)}",
        key="target.pair",
    )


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
    # Each dot at the turns it is found in both views (NaN at the others).
    keys = sorted({tuple(ij) for _, d1, _ in seen for ij in d1.index})
    column = {k: n for n, k in enumerate(keys)}
    points = np.full((len(seen), len(keys), 3), np.nan)
    for t, (_, d1, d2) in enumerate(seen):
        in2 = {tuple(ij): k for k, ij in enumerate(d2.index)}
        pairs = [(k, in2[tuple(ij)]) for k, ij in enumerate(d1.index) if tuple(ij) in in2]
        i1, i2 = np.array(pairs, dtype=np.int64).reshape(-1, 2).T
        cols = [column[tuple(ij)] for ij in d1.index[i1]]
        points[t, cols] = triangulate(P1, P2, d1.dots_px[i1], d2.dots_px[i2])
    angles = np.array([a for a, _, _ in seen])
    try:
        return fit_stage_axis(points, angles, min_radius_um=config.min_axis_radius_um)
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
