"""The main job on a dataset: calibrate its rig, detect and plan every bond, score the truth.

Each stage takes paths, skips work whose artifact already exists (unless ``overwrite``),
writes one artifact and returns its path; `run_pipeline` only chains them.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

from grasp.params import GraspParams
from recon.analyse import PreprocessConfig
from recon.calibration.compare import compare_calibrations
from recon.calibration.run import calibrate
from recon.detect import DetectConfig
from recon.io.calib import read_calib
from recon.io.calibration_check import (
    CalibrationCheck,
    read_calibration_check,
    write_calibration_check,
)
from recon.io.dataset import read_dataset
from recon.io.jsonfile import load_json, write_json
from recon.io.summary import read_summary
from recon.parallel import default_workers
from workbench.detection import detect_dataset
from workbench.evaluate import evaluate_results
from workbench.synth.calibration_scene import synth_calibration

log = logging.getLogger("fiberbond.pipeline")

SEQUENCE_SEED = 0


@dataclass(frozen=True)
class PipelineOutputs:
    """Where the main job put what it made."""

    sequence: Path  # sequence.json of the calibration sequence used
    calib: Path  # the solved calib.json
    calibration_check: Path  # calibration_check.json: solved vs the dataset's calibration
    detections: Path  # folder of <id>.json results and summary.json
    evaluation: Path | None  # evaluation.json: results against the truth (None without truth)


def calibration_sequence_stage(dataset_dir: Path, *, workers: int) -> Path:
    """Return the dataset's calibration ``sequence.json``, rendering it first if it is missing.

    A synthetic dataset ships only its true ``calib.json``; its dot-grid sequence is rendered
    with those cameras into ``DATASET/calibration/`` (git-ignored) the first time it is needed.
    """
    dataset = read_dataset(dataset_dir / "dataset.json")
    sequence_dir = dataset_dir / "calibration"
    sequence = sequence_dir / "sequence.json"
    if sequence.is_file():
        return sequence
    log.info("rendering the calibration sequence into %s", sequence_dir)
    return synth_calibration(sequence_dir, like=dataset.calib, seed=SEQUENCE_SEED, workers=workers)


def calibration_stage(sequence: Path, out: Path, *, workers: int, overwrite: bool) -> Path:
    """Solve ``calib.json`` from a calibration sequence (Section II.C), unless already there."""
    if out.is_file() and not overwrite:
        return out
    path, _ = calibrate(sequence, out, workers=workers)
    return path


def calibration_check_stage(solved: Path, reference: Path, out: Path) -> Path:
    """Compare the solved calibration with the reference one on held-out points."""
    comparison = compare_calibrations(read_calib(solved), read_calib(reference))
    return write_calibration_check(out, CalibrationCheck(solved, reference, comparison))


def detection_stage(
    dataset_dir: Path,
    calib: Path,
    out: Path,
    *,
    workers: int | None,
    scheduler: str | None = None,
    overwrite: bool,
) -> Path:
    """Detect and plan every bond with the solved calibration (III.A-E) into ``out``.

    Bonds whose results are current (same images, calibration, parameters and code) are kept;
    the others run through the bond executor (`workbench.executor`).
    """
    detect_dataset(
        dataset_dir / "dataset.json",
        out,
        config=DetectConfig(),
        preprocess=PreprocessConfig(),
        grasp=GraspParams(),
        calib_path=calib,
        workers=workers,
        scheduler=scheduler,
        overwrite=overwrite,
    )
    return out


def evaluation_stage(dataset_dir: Path, detections: Path, out: Path) -> Path | None:
    """Score the detections against the dataset's truth files, if it has any."""
    dataset = read_dataset(dataset_dir / "dataset.json")
    if all(entry.truth is None for entry in dataset.bonds):
        return None
    return write_json(out, evaluate_results(dataset_dir / "dataset.json", detections))


def run_pipeline(
    dataset_dir: str | Path,
    out_dir: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    overwrite: bool = False,
) -> PipelineOutputs:
    """Run the main job on a dataset and return where its outputs are.

    ``workers`` processes (default: this machine's cores) render, calibrate and detect;
    ``scheduler`` (a Dask address or ``"local"``) runs the detection on Dask instead.
    """
    dataset_dir, out_dir = Path(dataset_dir), Path(out_dir)
    workers = workers or default_workers()
    dataset = read_dataset(dataset_dir / "dataset.json")
    sequence = calibration_sequence_stage(dataset_dir, workers=workers)
    calib = calibration_stage(
        sequence, out_dir / "calib.json", workers=workers, overwrite=overwrite
    )
    check = calibration_check_stage(calib, dataset.calib, out_dir / "calibration_check.json")
    detections = detection_stage(
        dataset_dir, calib, out_dir / "detect", workers=workers, scheduler=scheduler,
        overwrite=overwrite,
    )  # fmt: skip
    evaluation = evaluation_stage(dataset_dir, detections, out_dir / "evaluation.json")
    return PipelineOutputs(
        sequence=sequence,
        calib=calib,
        calibration_check=check,
        detections=detections,
        evaluation=evaluation,
    )


def calibration_summary(outputs: PipelineOutputs) -> list[str]:
    """Lines summarising the solved calibration and its check, for the CLI to print."""
    fit = read_calib(outputs.calib).reprojection_rms_px
    check = read_calibration_check(outputs.calibration_check).comparison
    lines = ["camera frame  fit RMS px  held-out RMS px vs reference  triangulation RMS/max µm"]
    for frame_check in check.frames:
        frame = frame_check.frame
        for cam, rms in frame_check.reprojection_rms_px.items():
            lines.append(
                f"{cam:6} {frame:5}  {fit.get(cam, {}).get(frame, float('nan')):9.3f}"
                f"  {rms:28.3f}  {frame_check.triangulation_rms_um:7.2f} /"
                f" {frame_check.triangulation_max_um:.2f}"
            )
    lines.append(f"t_c error {check.t_c_error_px:.3f} px")
    if check.axis_point_error_um is not None:
        lines.append(
            f"stage axis error {check.axis_point_error_um:.2f} µm,"
            f" {check.axis_angle_error_deg:.4f} deg"
        )
    return lines


def detection_summary(outputs: PipelineOutputs) -> list[str]:
    """Lines summarising the detections and, with truth, their scores, for the CLI to print."""
    report = load_json(outputs.evaluation) if outputs.evaluation is not None else None
    summary = read_summary(outputs.detections / "summary.json")
    reasons = ", ".join(f"{k} {v}" for k, v in sorted(summary.reasons.items())) or "none"
    lines = [
        f"bonds: {summary.legal} legal ({summary.graspable} graspable), "
        f"{summary.illegal} illegal, {len(summary.errors)} errors; reasons: {reasons}"
    ]
    if report is None:
        return lines
    lines.append("id      case        legal (truth/got)  graspable (truth/got)  fibre error µm")
    for row in report["bonds"]:
        dist = f"{row['fiber_dist_um']:.1f}" if "fiber_dist_um" in row else "-"
        lines.append(
            f"{row['id']:7} {row['case'] or '-':11} {row['truth_legal']!s:>6}/{row['legal']!s:6}"
            f"   {row['truth_graspable']!s:>9}/{row['graspable']!s:6}        {dist}"
        )
    s = report["summary"]
    figures = {
        "legal agreement": s["legal_agreement"],
        "graspable agreement": s["graspable_agreement"],
        "grasp validity": s["grasp_validity"],
        "fibre error median µm": s["fiber_dist_um_median"],
        "bond point error median µm": s["bond_point_err_um_median"],
        "yield (truth / detected)": f"{s['yield_truth']:.2f} / {s['yield_detected']:.2f}",
    }
    for name, value in figures.items():
        shown = "-" if value is None else f"{value:.3f}" if isinstance(value, float) else value
        lines.append(f"{name:28} {shown}")
    return lines
