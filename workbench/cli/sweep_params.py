"""``sweep-params DATASET --grid NAME=V1,V2 ... --out DIR``: yield and error rate per grid point."""

from __future__ import annotations

import argparse
from pathlib import Path

from workbench.cli import HelpFormatter
from workbench.cli.study import (
    add_executor_flags,
    dataset_file,
    load_stage_configs,
    progress_reporter,
    summary_line,
)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``sweep-params`` subcommand."""
    parser = subparsers.add_parser(
        "sweep-params",
        help="re-plan a dataset's bonds over a grid of grasp parameters",
        description="Reconstruct every bond once (a study into DIR/study, resumed if it "
        "exists, or the study given by --study) and re-plan the grasp for every combination "
        "of the grid (the other parameters from --config, else Table I; Table I itself is "
        "always added). Writes DIR/sweep.parquet and DIR/sweep.csv (yield, and with truth "
        "the validity on the true fibres and the error rate, per combination) and "
        "DIR/plots/yield_vs_error_rate.png with the Pareto front and Table I marked.",
        formatter_class=HelpFormatter,
    )
    parser.add_argument("dataset", type=Path, metavar="DATASET", help="folder or dataset.json")
    parser.add_argument(
        "--grid",
        nargs="+",
        required=True,
        metavar="NAME=V1,V2",
        help="grasp parameters and their values, e.g. d_a_um=300,400,500 gamma_deg=20,30,40",
    )
    parser.add_argument("--out", type=Path, required=True, help="sweep folder")
    parser.add_argument(
        "--study", type=Path, default=None, help="reuse this study folder's results"
    )
    parser.add_argument(
        "--config", default=None, help="TOML file with [preprocess], [detect] and [grasp] tables"
    )
    parser.add_argument(
        "--calib", default=None, help="calib.json to use instead of the dataset's own"
    )
    add_executor_flags(parser)
    parser.set_defaults(run=_run)


def _run(args: argparse.Namespace) -> int:
    from workbench.study.run import run_study
    from workbench.study.sweep import parse_grid
    from workbench.study.sweep_run import run_sweep

    grid = parse_grid(args.grid)
    config, preprocess, grasp = load_stage_configs(args.config)
    dataset = dataset_file(args.dataset)
    study = args.study
    if study is None:
        study = args.out / "study"
        outputs = run_study(
            dataset,
            study,
            config=config,
            preprocess=preprocess,
            grasp=grasp,
            calib_path=args.calib,
            workers=args.workers,
            scheduler=args.scheduler,
            progress=progress_reporter("sweep-params"),
        )
        print(summary_line(outputs))
    sweep = run_sweep(dataset, study, args.out, grid, base=grasp, calib_path=args.calib)
    names = list(grid)
    print("  ".join(f"{n:>10}" for n in names) + "   graspable/legal  yield  error rate")
    for row in sweep.rows:
        values = "  ".join(f"{getattr(row.params, n):10g}" for n in names)
        rate = "-" if row.error_rate is None else f"{row.error_rate:.3f}"
        shown = "-" if row.yield_ is None else f"{row.yield_:.3f}"
        mark = "  (Table I)" if row.table_i else ""
        print(f"{values}   {row.graspable:>7}/{row.legal:<7}  {shown:>5}  {rate:>10}{mark}")
    print(f"table: {sweep.parquet}")
    if sweep.plot is not None:
        print(f"plot: {sweep.plot}")
    return 0
