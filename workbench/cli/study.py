"""``study DATASET --out DIR``: the morphology table, summary, plots and report of a dataset."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from workbench.cli import HelpFormatter


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``study`` subcommand."""
    parser = subparsers.add_parser(
        "study",
        help="detect and plan every bond, then the morphology table, plots and report",
        description="Detect and plan the grasp of every bond of a dataset into "
        "DIR/results/<id>.json, then write one row per bond (morphology, plan, thresholds, "
        "timings and, with truth, the errors) as DIR/bonds.parquet and DIR/bonds.csv, "
        "DIR/summary.json, the plots DIR/plots/*.png and DIR/report.html. Bonds whose results "
        "are current (same images, calibration, truth, parameters and code) are not redone; a "
        "bond that fails becomes a row with its error and the exit code is 1. With "
        "--crosscheck every legal bond with a sweep is also reconstructed from its sweep and "
        "checked against the stereo (as the crosscheck command, outputs in "
        "DIR/crosscheck/<id>/), and suspect and the disagreement go in the table.",
        formatter_class=HelpFormatter,
    )
    parser.add_argument("dataset", type=Path, metavar="DATASET", help="folder or dataset.json")
    parser.add_argument("--out", type=Path, required=True, help="study folder")
    parser.add_argument(
        "--config",
        default=None,
        help="TOML file with [preprocess], [detect], [grasp] and (for --crosscheck) "
        "[multiview] tables",
    )
    parser.add_argument(
        "--calib", default=None, help="calib.json to use instead of the dataset's own"
    )
    parser.add_argument(
        "--crosscheck",
        action="store_true",
        help="cross-check every legal bond that has a sweep against its multi-view "
        "reconstruction (about 5 CPU seconds per full-resolution 12-angle sweep)",
    )
    parser.add_argument(
        "--threshold-um",
        type=float,
        default=15.0,
        help="with --crosscheck: grasp- or bond-point disagreement that is suspect (µm)",
    )
    add_executor_flags(parser)
    parser.set_defaults(run=_run)


def add_executor_flags(parser: argparse.ArgumentParser) -> None:
    """``--workers``, ``--scheduler`` and ``--overwrite``, as ``detect --dataset`` has them."""
    parser.add_argument(
        "--workers", type=int, default=None, help="local processes (default: the cores)"
    )
    parser.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDR",
        help="run on a Dask cluster: its scheduler tcp://host:port, or 'local' for a "
        "LocalCluster of --workers processes (default: local processes, no Dask)",
    )
    parser.add_argument(
        "--overwrite", action="store_true", help="redo bonds whose results are current"
    )


def load_stage_configs(
    path: str | None, *, extra_tables: tuple[str, ...] = ()
) -> tuple[Any, Any, Any]:
    """The (DetectConfig, PreprocessConfig, GraspParams) of a TOML file (defaults for None).

    Tables other than [preprocess], [detect], [grasp] and ``extra_tables`` are refused.
    """
    from grasp.params import load_grasp_params
    from recon.io.config import check_toml_tables, config_from_toml
    from recon.params import PreprocessConfig, load_detect_config

    if path is not None:
        check_toml_tables(path, ("preprocess", "detect", "grasp", *extra_tables))
    return (
        load_detect_config(path),
        config_from_toml(PreprocessConfig, path, section="preprocess"),
        load_grasp_params(path),
    )


def dataset_file(path: Path) -> Path:
    """``dataset.json`` of a dataset folder, or the path itself when it names the file."""
    return path / "dataset.json" if path.is_dir() else path


def progress_reporter(command: str) -> Any:
    """A progress callback: a tqdm bar with rate and ETA on a terminal, else plain lines."""
    from tqdm import tqdm

    state: dict[str, Any] = {}

    def report(bond_id: str, done: int, total: int) -> None:
        if sys.stderr.isatty():
            bar = state.get("bar")
            if bar is None:
                bar = state["bar"] = tqdm(total=total, unit="bond", desc=command)
            bar.update(done - bar.n)
            if done == total:
                bar.close()
        else:
            print(f"fiberbond {command}: {done}/{total} bonds (last {bond_id})", file=sys.stderr)

    return report


def _run(args: argparse.Namespace) -> int:
    from recon.io.config import config_from_toml
    from recon.multiview.reconstruct import MultiviewConfig
    from workbench.study.bond import StudyCrosscheck
    from workbench.study.run import run_study

    tables = ("multiview",) if args.crosscheck else ()
    config, preprocess, grasp = load_stage_configs(args.config, extra_tables=tables)
    crosscheck = None
    if args.crosscheck:
        multiview = config_from_toml(MultiviewConfig, args.config, section="multiview")
        crosscheck = StudyCrosscheck(multiview, args.out / "crosscheck", args.threshold_um)
    outputs = run_study(
        dataset_file(args.dataset),
        args.out,
        config=config,
        preprocess=preprocess,
        grasp=grasp,
        calib_path=args.calib,
        workers=args.workers,
        scheduler=args.scheduler,
        overwrite=args.overwrite,
        progress=progress_reporter("study"),
        crosscheck=crosscheck,
    )
    print(summary_line(outputs))
    print(f"report: {outputs.report}")
    return 1 if outputs.failed else 0


def summary_line(outputs: Any) -> str:
    """One line on what a study did, and where its table is."""
    from recon.io.jsonfile import load_json

    s = load_json(outputs.summary)
    shown = "n/a" if s["yield"] is None else f"{s['yield']:.1%}"
    failed = f", failed: {', '.join(outputs.failed)}" if outputs.failed else ""
    return (
        f"{s['bonds']} bonds ({outputs.studied} studied now, {outputs.reused} from before): "
        f"{s['legal']} legal, {s['graspable']} graspable, yield {shown}{failed}; "
        f"table {outputs.parquet}"
    )
