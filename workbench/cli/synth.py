"""``fiberbond synth OUT``: write a dataset of synthetic bonds with ground truth."""

from __future__ import annotations

import argparse

from recon.errors import InputError
from recon.io.config import config_from_toml
from workbench.cli import HelpFormatter
from workbench.synth.bond import CASES, SynthConfig
from workbench.synth.dataset import parse_cases, synth_dataset


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``synth`` subcommand."""
    parser = subparsers.add_parser(
        "synth",
        help="write a dataset of synthetic bonds with exact calibration and truth",
        description=(
            "Write OUT/dataset.json, OUT/calib.json (the true calibration of a random rig) and "
            "per bond OUT/<id>/c1.png, c2.png and truth.json. The same seed gives the same bytes."
        ),
        formatter_class=HelpFormatter,
    )
    parser.add_argument("out", metavar="OUT", help="folder to write the dataset into")
    parser.add_argument("--n", type=int, default=6, help="number of bonds")
    parser.add_argument("--seed", type=int, default=0, help="master seed")
    parser.add_argument(
        "--scale", type=float, default=1.0, help="image size factor (1.0: 2452x2056 px)"
    )
    parser.add_argument(
        "--cases",
        nargs="+",
        default=None,
        help=f"cases to cycle through, comma or space separated, of: {', '.join(CASES)} "
        "(none: about 70%% legal and 10%% each of t-junction, separate, triple)",
    )
    parser.add_argument(
        "--config", default=None, help="TOML file whose [synth] table overrides SynthConfig"
    )
    parser.add_argument(
        "--sweep",
        type=int,
        default=0,
        metavar="K",
        help="also render each bond at K stage angles over a full turn (sweep.json; 0: none)",
    )
    parser.set_defaults(run=_run)


def _run(args: argparse.Namespace) -> int:
    if args.n < 1:
        raise InputError(None, f"--n must be at least 1, got {args.n}")
    if not 0.05 <= args.scale <= 4.0:
        raise InputError(None, f"--scale must be between 0.05 and 4, got {args.scale}")
    try:
        cases = parse_cases(args.cases)
    except ValueError as exc:
        raise InputError(None, str(exc), key="--cases") from None
    try:
        config = config_from_toml(SynthConfig, args.config, section="synth")
    except ValueError as exc:
        raise InputError(args.config, str(exc), key="synth") from None
    if args.sweep < 0:
        raise InputError(None, f"--sweep must be 0 or more, got {args.sweep}")
    path = synth_dataset(
        args.out, n=args.n, seed=args.seed, scale=args.scale, cases=cases, config=config,
        sweep=args.sweep,
    )  # fmt: skip
    print(f"wrote {args.n} bonds: {path}")
    return 0
