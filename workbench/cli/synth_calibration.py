"""``synth-calibration OUT``: render a synthetic calibration sequence."""

from __future__ import annotations

import argparse
from pathlib import Path

from workbench.cli import HelpFormatter
from workbench.synth.calibration_scene import synth_calibration


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``synth-calibration`` subcommand."""
    parser = subparsers.add_parser(
        "synth-calibration",
        help="render dot-grid and test-target images with sensor readings (sequence.json)",
        description="Render each gripper's dot grid at 32 positions in both cameras, and the "
        "test target at several stage turns, with the cameras of --like or of a new random rig; "
        "write sequence.json and the true calibration calib_true.json.",
        formatter_class=HelpFormatter,
    )
    parser.add_argument("out", type=Path, metavar="OUT", help="folder to write the sequence to")
    parser.add_argument(
        "--like",
        type=Path,
        default=None,
        help="calib.json whose cameras to use (default: a new random rig)",
    )
    parser.add_argument("--seed", type=int, default=0, help="random seed")
    parser.add_argument(
        "--scale", type=_positive, default=1.0, help="image size factor (same field of view)"
    )
    parser.add_argument(
        "--workers", type=_count, default=2, help="processes rendering images in parallel"
    )
    parser.set_defaults(run=_run)


def _run(args: argparse.Namespace) -> int:
    path = synth_calibration(
        args.out, like=args.like, seed=args.seed, scale=args.scale, workers=args.workers
    )
    print(f"wrote {path} and {path.parent / 'calib_true.json'}")
    return 0


def _positive(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text}")
    return value


def _count(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text}")
    return value
