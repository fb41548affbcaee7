"""``pipeline DATASET --out OUT``: the main job on a dataset (the README's first command)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from recon.io.summary import read_summary
from workbench.cli import HelpFormatter, add_executor_args
from workbench.pipeline import calibration_summary, detection_summary, run_pipeline


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``pipeline`` subcommand."""
    parser = subparsers.add_parser(
        "pipeline",
        help="calibrate a dataset's rig, detect and plan every bond, score against truth",
        description="Run the main job on a dataset: solve calib.json from a calibration "
        "sequence and compare it with the dataset's calibration (the sequence named by "
        "--sequence; for a dataset marked synthetic, one rendered from its true cameras; "
        "otherwise the dataset's calib.json is used as given), detect and plan the grasp of "
        "every bond (Table I), score the results against the dataset's truth files, and study "
        "every bond (morphology table, plots, OUT/study/report.html). Stages whose outputs are "
        "current are kept.",
        formatter_class=HelpFormatter,
    )
    parser.add_argument("dataset", type=Path, metavar="DATASET", help="folder of dataset.json")
    parser.add_argument("--out", type=Path, required=True, help="folder for the outputs")
    parser.add_argument(
        "--sequence",
        type=Path,
        default=None,
        help="calibration sequence (folder of sequence.json) to solve the cameras from",
    )
    add_executor_args(parser)
    parser.set_defaults(run=_run)


def _run(args: argparse.Namespace) -> int:
    start = time.perf_counter()
    outputs = run_pipeline(
        args.dataset, args.out, workers=args.workers, scheduler=args.scheduler,
        overwrite=args.overwrite, sequence=args.sequence,
    )  # fmt: skip
    print("\n".join(calibration_summary(outputs)))
    print()
    print("\n".join(detection_summary(outputs)))
    print()
    if outputs.sequence is not None and outputs.calibration_check is not None:
        print(f"calibration sequence: {outputs.sequence}")
        print(f"solved calibration:   {outputs.calib}")
        print(f"calibration check:    {outputs.calibration_check}")
    else:
        print(f"calibration (given):  {outputs.calib}")
    print(f"detections:           {outputs.detections}")
    if outputs.evaluation is not None:
        print(f"evaluation:           {outputs.evaluation}")
    print(f"study report:         {outputs.study}")
    print(f"done in {time.perf_counter() - start:.1f} s")
    errors = read_summary(outputs.detections / "summary.json").errors
    return 1 if errors else 0
