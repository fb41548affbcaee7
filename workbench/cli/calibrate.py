"""``calibrate SEQUENCE_DIR --out calib.json``: solve the camera matrices from a grid sequence."""

from __future__ import annotations

import argparse
from pathlib import Path

from recon.calibration import CalibrateConfig, CalibrationReport, calibrate
from recon.calibration.compare import cameras_mirrored
from recon.io.calib import Calibration, read_calib
from recon.io.config import config_from_toml
from recon.io.dataset import read_dataset
from recon.io.jsonfile import load_json
from workbench.cli import HelpFormatter


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``calibrate`` subcommand."""
    parser = subparsers.add_parser(
        "calibrate",
        help="solve camera matrices, t_c and the stage axis from a dot-grid sequence",
        description="Detect the dot grids of a calibration sequence (sequence.json), solve each "
        "camera matrix by normalised DLT refined by Levenberg-Marquardt, measure t_c and the "
        "rotary-stage axis from the test target, and write calib.json.",
        formatter_class=HelpFormatter,
    )
    parser.add_argument(
        "sequence",
        type=Path,
        metavar="SEQUENCE_DIR",
        help="folder holding sequence.json (or the file itself)",
    )
    parser.add_argument(
        "--out", type=Path, default=Path("calib.json"), help="where to write the calibration"
    )
    parser.add_argument(
        "--config",
        type=Path,
        default=None,
        help="TOML file whose [calibrate] table overrides the stage settings",
    )
    parser.add_argument(
        "--workers", type=_count, default=2, help="processes detecting grids in parallel"
    )
    parser.add_argument(
        "--reference",
        type=Path,
        default=None,
        help="calib.json, or a dataset (folder or dataset.json) whose calib.json, the cameras' "
        "names must agree with: warn when the solved C1 and C2 are mirrored against it",
    )
    parser.set_defaults(run=_run)


def _run(args: argparse.Namespace) -> int:
    config = config_from_toml(CalibrateConfig, args.config, section="calibrate")
    reference = None if args.reference is None else _reference_calib(args.reference)
    path, report = calibrate(args.sequence, args.out, config=config, workers=args.workers)
    print(format_report(report, warn_rms_px=config.warn_rms_px))
    if reference is not None and cameras_mirrored(report.calibration, reference):
        print(
            f"WARNING: the solved cameras are mirrored against {reference.source}: its C1 "
            "matches the solved C2 and its C2 the solved C1 (C1 and C2 swapped in the "
            "sequence, or in the dataset?)"
        )
    print(f"wrote {path}")
    return 0


def format_report(report: CalibrationReport, *, warn_rms_px: float) -> str:
    """The per-matrix table, the rejected images, t_c and the stage axis, as text."""
    lines = ["camera frame points  rms_px  max_px"]
    for m in report.matrices:
        flag = f"  WARNING: above {warn_rms_px:.2f} px" if m.rms_px > warn_rms_px else ""
        lines.append(
            f"{m.camera:<6} {m.frame:<5} {m.n_points:>6}  {m.rms_px:6.3f}  {m.max_px:6.3f}{flag}"
        )
    lines.append(f"images: {report.n_images}, rejected: {len(report.rejections)}")
    lines.extend(f"  rejected {r.image}: {r.reason} ({r.detail})" for r in report.rejections)
    tu, tv = report.calibration.t_c_px
    lines.append(f"t_c: [{tu:.3f}, {tv:.3f}] px")
    stage = report.calibration.stage
    if stage is not None and report.stage_fit is not None:
        x, y, z = stage.point_um
        dx, dy, dz = stage.direction
        lines.append(
            f"stage axis ({stage.frame}): point [{x:.2f}, {y:.2f}, {z:.2f}] µm, "
            f"direction [{dx:.5f}, {dy:.5f}, {dz:.5f}], circle rms {report.stage_fit.rms_um:.3f} µm"
        )
    else:
        lines.append("stage axis: not measured")
    return "\n".join(lines)


def _reference_calib(path: Path) -> Calibration:
    """The calibration of ``--reference``: a calib.json, or a dataset's."""
    if path.is_dir():
        path = path / "dataset.json"
    if path.is_file() and load_json(path).get("format", "").startswith("fiberbond-dataset/"):
        return read_calib(read_dataset(path).calib)
    return read_calib(path)


def _count(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text}")
    return value
