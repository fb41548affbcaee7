"""The main job on a dataset: calibrate its rig, detect and plan every bond, score, study.

Each stage takes paths, writes one artifact carrying a provenance block (what it was made
from: input files, parameters, code version; `workbench.provenance`) and returns its path. A
stage whose artifact is current is skipped (unless ``overwrite``); one made from anything else
is redone, and the artifact of a stage that does not run this time is removed, so an ``OUT``
folder never mixes two datasets. `run_pipeline` only chains the stages.

Calibration: a dataset marked ``"synthetic": true`` (``fiberbond synth`` writes it) has its
dot-grid sequence rendered from its true ``calib.json`` and solved, then checked against that
truth. A sequence the user names (``--sequence``) is solved and checked against the dataset's
``calib.json``. Any other dataset's ``calib.json`` is used as given: rendering a sequence from
it and "checking" the solve against it would only test the workbench against itself.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from grasp.params import GraspParams
from recon.calibration.compare import cameras_mirrored, compare_calibrations
from recon.calibration.run import CalibrateConfig, calibrate_sequence
from recon.errors import FormatError
from recon.io.calib import read_calib, write_calib
from recon.io.calibration_check import (
    CalibrationCheck,
    read_calibration_check,
    write_calibration_check,
)
from recon.io.calibration_report import REPORT_NAME, read_report, write_report
from recon.io.config import config_to_dict
from recon.io.dataset import Dataset, read_dataset
from recon.io.jsonfile import load_json, relative_path, write_json
from recon.io.sequence import read_sequence
from recon.io.summary import read_summary
from recon.parallel import default_workers
from recon.params import DetectConfig, PreprocessConfig
from workbench.detect_stage import check_out_dir, detect_dataset
from workbench.evaluate import evaluate_results
from workbench.provenance import KEY, is_current, provenance
from workbench.study.run import run_study
from workbench.synth.calibration_scene import synth_calibration

log = logging.getLogger("fiberbond.pipeline")

SEQUENCE_SEED = 0


@dataclass(frozen=True)
class PipelineOutputs:
    """Where the main job put what it made."""

    sequence: Path | None  # sequence.json solved (None: the dataset's calib.json as given)
    calib: Path  # the calib.json used for detection (solved, or the dataset's)
    calibration_check: Path | None  # calibration_check.json: solved vs the dataset's calib
    detections: Path  # folder of <id>.json results and summary.json
    evaluation: Path | None  # evaluation.json: results against the truth (None without truth)
    study: Path  # report.html of the study (morphology table, plots) of every bond
    mirrored: bool = False  # the solved cameras are C1/C2 swapped against the dataset's
    calibration_report: Path | None = None  # calibration_report.json: every image's grid


def is_synthetic(dataset: Dataset) -> bool:
    """Whether ``dataset.json`` is marked ``"synthetic": true`` (written by ``synth``)."""
    marker = dataset.extra.get("synthetic", False)
    if not isinstance(marker, bool):
        raise FormatError(dataset.source, f"expected true or false, got {marker!r}",
                          key="synthetic")  # fmt: skip
    return marker


def calibration_sequence_stage(dataset: Dataset, *, workers: int, overwrite: bool) -> Path:
    """Return a synthetic dataset's calibration ``sequence.json``, rendering it if needed.

    The sequence is rendered with the dataset's true cameras into ``DATASET/calibration/``
    (git-ignored); it is rendered again when the dataset's ``calib.json``, the seed or the
    code differ from what the existing one was made with.
    """
    dataset_dir = Path(dataset.calib).parent if dataset.source is None else dataset.source.parent
    sequence_dir = dataset_dir / "calibration"
    block = provenance("render-calibration", {"calib": dataset.calib}, {"seed": SEQUENCE_SEED})
    sequence = sequence_dir / "sequence.json"
    if not overwrite and sequence.is_file():
        try:
            if read_sequence(sequence).extra.get(KEY) == block:
                return sequence
        except FormatError as exc:  # e.g. an image deleted: render it again
            log.info("rendering the calibration sequence again: %s", exc)
    log.info("rendering the calibration sequence into %s", sequence_dir)
    return synth_calibration(
        sequence_dir, like=dataset.calib, seed=SEQUENCE_SEED, workers=workers,
        extra={KEY: block},
    )  # fmt: skip


def calibration_stage(sequence: Path, out: Path, *, workers: int, overwrite: bool) -> Path:
    """Solve ``calib.json`` from a calibration sequence (Section II.C), unless it is current.

    Current: made from the same ``sequence.json`` and images, settings and code, with its
    ``calibration_report.json`` (every image's grid, docs/formats.md) beside it, which is
    written with it.
    """
    config = CalibrateConfig()
    parsed = read_sequence(sequence)
    block = provenance(
        "calibrate",
        {"sequence": parsed.source or sequence},
        config_to_dict(config),
        file_sets={"images": _sequence_images(parsed)},
    )
    report_path = out.parent / REPORT_NAME
    if not overwrite and out.is_file():
        try:
            if is_current(read_calib(out).extra, block) and read_report(report_path).calib == out:
                return out
        except FormatError as exc:  # damaged or without its report: solve again
            log.info("solving the calibration again: %s", exc)
    report = calibrate_sequence(sequence, config=config, workers=workers)
    calibration = report.calibration
    # The report first: a current calib.json then always has its own report beside it.
    write_report(report_path, report, calib=out, config=config)
    return write_calib(out, replace(calibration, extra={**calibration.extra, KEY: block}))


def calibration_check_stage(solved: Path, reference: Path, out: Path) -> Path:
    """Compare the solved calibration with the reference one on held-out points."""
    comparison = compare_calibrations(read_calib(solved), read_calib(reference))
    block = provenance("calibration-check", {"solved": solved, "reference": reference}, {})
    return write_calibration_check(
        out, CalibrationCheck(solved, reference, comparison, extra={KEY: block})
    )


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


def evaluation_stage(dataset: Dataset, detections: Path, out: Path) -> Path | None:
    """Score the detections against the dataset's truth files, if it has any."""
    if all(entry.truth is None for entry in dataset.bonds):
        return None
    assert dataset.source is not None  # read from its file
    block = provenance(
        "evaluate", {"dataset": dataset.source, "summary": detections / "summary.json"}, {}
    )
    return write_json(out, {**evaluate_results(dataset.source, detections), KEY: block})


def study_stage(
    dataset_dir: Path,
    calib: Path,
    out: Path,
    *,
    workers: int | None,
    scheduler: str | None = None,
    overwrite: bool,
) -> Path:
    """Study every bond with the calibration used: table, summary, plots, ``report.html``.

    Bonds whose study results are current are kept, as in the detection stage.
    """
    outputs = run_study(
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
    return outputs.report


def run_pipeline(
    dataset_dir: str | Path,
    out_dir: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    overwrite: bool = False,
    sequence: str | Path | None = None,
) -> PipelineOutputs:
    """Run the main job on a dataset and return where its outputs are.

    ``workers`` processes (default: this machine's cores) render, calibrate and detect;
    ``scheduler`` (a Dask address or ``"local"``) runs the detection on Dask instead.
    ``sequence`` names a calibration sequence to solve instead of the dataset's calibration.

    Raises
    ------
    OutputError
        ``out_dir`` cannot be written (checked before any work).
    """
    dataset_dir, out_dir = Path(dataset_dir), Path(out_dir)
    workers = workers or default_workers()
    dataset = read_dataset(dataset_dir / "dataset.json")
    synthetic = is_synthetic(dataset)
    check_out_dir(out_dir)
    solved = out_dir / "calib.json"
    check_path = out_dir / "calibration_check.json"
    chosen: Path | None = None
    if sequence is not None:
        chosen = Path(sequence)
    elif synthetic:
        chosen = calibration_sequence_stage(dataset, workers=workers, overwrite=overwrite)
    mirrored = False
    if chosen is None:
        log.info("%s is not marked synthetic: its calib.json is used as given", dataset.source)
        for stale in (solved, check_path, out_dir / REPORT_NAME):  # from a run that calibrated
            stale.unlink(missing_ok=True)
        calib, check = Path(dataset.calib), None
    else:
        calib = calibration_stage(chosen, solved, workers=workers, overwrite=overwrite)
        check = calibration_check_stage(calib, dataset.calib, check_path)
        mirrored = cameras_mirrored(read_calib(calib), read_calib(dataset.calib))
        if mirrored:
            log.warning(
                "the solved cameras are mirrored against %s: its C1 matches the solved C2 "
                "and its C2 the solved C1 (C1 and C2 swapped in the sequence?)",
                dataset.calib,
            )
    detections = detection_stage(
        dataset_dir, calib, out_dir / "detect", workers=workers, scheduler=scheduler,
        overwrite=overwrite,
    )  # fmt: skip
    evaluation = evaluation_stage(dataset, detections, out_dir / "evaluation.json")
    if evaluation is None:
        (out_dir / "evaluation.json").unlink(missing_ok=True)
    study = study_stage(
        dataset_dir, calib, out_dir / "study", workers=workers, scheduler=scheduler,
        overwrite=overwrite,
    )  # fmt: skip
    return PipelineOutputs(
        sequence=chosen if chosen is None else _sequence_file(chosen),
        calib=calib,
        calibration_check=check,
        calibration_report=None if chosen is None else out_dir / REPORT_NAME,
        detections=detections,
        evaluation=evaluation,
        study=study,
        mirrored=mirrored,
    )


def _sequence_file(sequence: Path) -> Path:
    return sequence / "sequence.json" if sequence.is_dir() else sequence


def _sequence_images(sequence: Any) -> list[Path]:
    """Every image a calibration sequence lists, once each, in a fixed order."""
    paths = [p for m in sequence.manipulators.values() for pos in m.positions
             for p in pos.images.values()]  # fmt: skip
    paths += list(sequence.target.pair.values())
    paths += [p for turn in sequence.target.turns for p in turn.images.values()]
    return sorted(set(paths))


def calibration_summary(outputs: PipelineOutputs) -> list[str]:
    """Lines summarising the solved calibration and its check, for the CLI to print."""
    if outputs.calibration_check is None:
        return [
            f"calibration: {outputs.calib} as given (the dataset is not marked synthetic and "
            "no --sequence was named, so nothing was calibrated or checked)"
        ]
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
    if outputs.calibration_report is not None:
        report = read_report(outputs.calibration_report)
        lines.append(f"grid images: {len(report.detections)}, rejected: {len(report.rejected)}")
        lines.extend(
            f"  rejected {relative_path(d.image, outputs.calibration_report.parent)}: "
            f"{d.reason} ({d.detail})"
            for d in report.rejected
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
