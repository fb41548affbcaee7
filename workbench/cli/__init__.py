"""The ``fiberbond`` command line (also ``python -m workbench``): parsing only.

Each subcommand lives in ``workbench/cli/<name>.py`` with ``register(subparsers)``, which adds
its parser and sets ``run(args) -> int``, and is listed in `COMMANDS` with its one-line help.
Only the module of the command that runs is imported (the others' vision stacks would cost
seconds of start-up); ``--help`` lists every command from `COMMANDS`. Exit codes: 0 success,
1 failed run (bad input, a bond that failed), 2 bad usage (including an --out that cannot be
written, `OutputError`).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Collection, Sequence

from recon.errors import InputError, OutputError


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Show each flag's default, unless the help already names it or there is none."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if action.default is None or action.default is argparse.SUPPRESS or "(default" in text:
            return text
        return super()._get_help_string(action)


COMMANDS: dict[str, str] = {
    # module in workbench/cli/ (the command is its name with "-" for "_"): its one-line help
    "synth": "write a dataset of synthetic bonds with exact calibration and truth",
    "synth_calibration": "render dot-grid and test-target images with sensor readings "
    "(sequence.json)",
    "calibrate": "solve camera matrices, t_c and the stage axis from a dot-grid sequence",
    "pipeline": "calibrate a dataset's rig, detect and plan every bond, score against truth",
    "detect": "detect a bond in an image pair and reconstruct its two fibres",
    "review": "render every bond's plan and write a review sheet, or serve the review app",
    "crosscheck": "reconstruct a rotary-stage sweep from all its views and check a stereo result",
    "study": "detect and plan every bond, then the morphology table, plots and report",
    "dataset": "make datasets from captured images",
    "sweep_params": "re-plan a dataset's bonds over a grid of grasp parameters",
}


def build_parser(commands: Collection[str] | None = None) -> argparse.ArgumentParser:
    """Build the parser; the full parsers of ``commands`` (names as typed; None: all)."""
    parser = argparse.ArgumentParser(
        prog="fiberbond",
        description="Fibre-bond workbench: synthetic bonds, calibration, detection, rig runs.",
        formatter_class=HelpFormatter,
    )
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module, help_text in COMMANDS.items():
        name = module.replace("_", "-")
        if commands is None or name in commands:
            importlib.import_module(f"workbench.cli.{module}").register(subparsers)
        else:
            subparsers.add_parser(name, help=help_text)
    return parser


def named_command(argv: Sequence[str]) -> str | None:
    """The subcommand named in ``argv`` (its first word that is not an option), or None."""
    return next((word for word in argv if not word.startswith("-")), None)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit code."""
    argv = sys.argv[1:] if argv is None else list(argv)
    command = named_command(argv)
    parser = build_parser(() if command is None else (command,))
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.WARNING - 10 * min(args.verbose, 2),
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        return int(args.run(args))
    except OutputError as exc:  # an unusable --out is bad usage, found before any work
        print(f"fiberbond {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except InputError as exc:
        print(f"fiberbond {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"fiberbond {args.command}: interrupted", file=sys.stderr)
        return 130


def workers_arg(text: str) -> int:
    """Parse ``--workers``: a whole number of processes, at least 1."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}")
    return value


def add_executor_args(parser: argparse.ArgumentParser) -> None:
    """Add ``--workers``, ``--scheduler`` and ``--overwrite`` of the bond executor."""
    parser.add_argument(
        "--workers",
        type=workers_arg,
        default=None,
        help="processes for the bonds (default: this machine's cores; 1 runs in-process)",
    )
    parser.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run the bonds on a Dask scheduler (tcp://host:port), or 'local' for a Dask "
        "LocalCluster of --workers processes (default: a local process pool)",
    )
    parser.add_argument(
        "--overwrite",
        action="store_true",
        help="redo all work, even results that are current (same inputs, settings and code)",
    )
