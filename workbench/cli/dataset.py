"""``dataset import FOLDER --calib calib.json --out DIR``: captured pairs into a dataset."""

from __future__ import annotations

import argparse
from pathlib import Path

from workbench.cli import HelpFormatter


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``dataset`` subcommand and its ``import`` action."""
    parser = subparsers.add_parser(
        "dataset", help="make datasets from captured images", formatter_class=HelpFormatter
    )
    actions = parser.add_subparsers(dest="action", required=True, metavar="ACTION")
    imp = actions.add_parser(
        "import",
        help="build a fiberbond-dataset/1 from a folder of captured image pairs",
        description="Find the pairs <id>_C1.png / <id>_C2.png (or .tif, .tiff; 8 or 16 bit) "
        "in FOLDER, or read them from a CSV with the header id,C1,C2 (paths relative to the "
        "CSV), check every image's size against the calibration, and write DIR/dataset.json, "
        "DIR/calib.json and DIR/images/<id>/c1.png, c2.png as 8-bit PNG. A 16-bit image is "
        "divided by 2^(bits - 8) (one factor for the whole dataset, rounding down).",
        formatter_class=HelpFormatter,
    )
    imp.add_argument("source", type=Path, metavar="FOLDER", help="image folder or pairs CSV")
    imp.add_argument("--calib", type=Path, required=True, help="the rig's calib.json")
    imp.add_argument("--out", type=Path, required=True, help="folder for the new dataset")
    imp.add_argument("--name", default=None, help="dataset name (default: the folder's name)")
    imp.add_argument(
        "--bits", type=int, default=16, help="significant bits of 16-bit images (e.g. 12)"
    )
    imp.set_defaults(run=_run_import)


def _run_import(args: argparse.Namespace) -> int:
    from workbench.study.importer import find_pairs, import_dataset, read_pairs_csv

    source: Path = args.source
    pairs = read_pairs_csv(source) if source.suffix.lower() == ".csv" else find_pairs(source)
    name = args.name or (source.stem if source.is_file() else source.resolve().name)
    path = import_dataset(pairs, args.calib, args.out, name=name, bits=args.bits)
    print(f"{len(pairs)} bonds imported: {path}")
    return 0
