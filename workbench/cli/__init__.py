"""The ``fiberbond`` command line (also ``python -m workbench``): parsing only.

Each subcommand lives in ``workbench/cli/<name>.py`` with ``register(subparsers)``, which adds
its parser and sets ``run(args) -> int``. Exit codes: 0 success, 1 failed run, 2 bad usage.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence

from recon.errors import InputError


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Show each flag's default, unless the help already names it or there is none."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if action.default is None or action.default is argparse.SUPPRESS or "(default" in text:
            return text
        return super()._get_help_string(action)


COMMANDS: tuple[str, ...] = ("synth", "synth_calibration", "calibrate", "pipeline", "detect")
COMMANDS += ("run", "validate")


def build_parser() -> argparse.ArgumentParser:
    """Build the parser with every subcommand registered."""
    parser = argparse.ArgumentParser(
        prog="fiberbond",
        description="Fibre-bond workbench: synthetic bonds, calibration, detection, rig runs.",
        formatter_class=HelpFormatter,
    )
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"workbench.cli.{name}").register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.WARNING - 10 * min(args.verbose, 2),
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        return int(args.run(args))
    except InputError as exc:
        print(f"fiberbond {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"fiberbond {args.command}: interrupted", file=sys.stderr)
        return 130
