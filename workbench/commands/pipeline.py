"""``pipeline DATASET --out OUT``: the main job on a dataset (the README's first command)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from workbench.commands import HelpFormatter
from workbench.pipeline import calibration_summary, run_pipeline


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``pipeline`` subcommand."""
    parser = subparsers.add_parser(
        "pipeline",
        help="calibrate a dataset's rig and check the calibration",
        description="Run the main job on a dataset: render its calibration sequence if it is "
        "missing, solve calib.json from it, and compare it with the dataset's calibration.",
        formatter_class=HelpFormatter,
    )
    parser.add_argument("dataset", type=Path, metavar="DATASET", help="folder of dataset.json")
    parser.add_argument("--out", type=Path, required=True, help="folder for the outputs")
    parser.add_argument("--workers", type=int, default=2, help="processes for image work")
    parser.add_argument(
        "--overwrite", action="store_true", help="redo stages whose outputs already exist"
    )
    parser.set_defaults(run=_run)


def _run(args: argparse.Namespace) -> int:
    start = time.perf_counter()
    outputs = run_pipeline(args.dataset, args.out, workers=args.workers, overwrite=args.overwrite)
    print("\n".join(calibration_summary(outputs)))
    print(f"calibration sequence: {outputs.sequence}")
    print(f"solved calibration:   {outputs.calib}")
    print(f"calibration check:    {outputs.calibration_check}")
    print(f"done in {time.perf_counter() - start:.1f} s")
    return 0
