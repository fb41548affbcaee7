"""The study stage: every bond of a dataset studied, then the table, summary, plots and report.

Layout of a study folder ``DIR``: ``results/<id>.json`` (``fiberbond-detect/1`` with the
bond's table row under ``study_row`` and the executor's ``provenance``), ``bonds.parquet``,
``bonds.csv``, ``summary.json``, ``plots/*.png`` and ``report.html``.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from grasp.params import GraspParams
from recon.io.calib import read_calib
from recon.io.config import config_to_dict
from recon.io.dataset import BondEntry, read_dataset
from recon.io.jsonfile import write_json
from recon.io.sweep import read_sweep
from recon.params import DetectConfig, PreprocessConfig, detect_params
from workbench.detect_stage import check_out_dir
from workbench.executor import BondOutcome, run_bonds
from workbench.study.bond import StudyCrosscheck, StudyWork
from workbench.study.morphology import TANGENT_HALF_ARC_UM
from workbench.study.plots import write_plots
from workbench.study.report import render_report, write_report
from workbench.study.summary import study_summary
from workbench.study.table import build_table, write_table

logger = logging.getLogger("fiberbond.study")

STAGE = "study"
"""The stage name in the provenance block of a study's results."""
Progress = Callable[[str, int, int], None]  # (bond id, bonds done, bonds to do)


@dataclass(frozen=True)
class StudyOutputs:
    """Where a study put what it made, and what this run did."""

    folder: Path
    parquet: Path
    csv: Path
    summary: Path
    report: Path
    plots: tuple[Path, ...]
    studied: int  # bonds computed by this run (failed ones included)
    reused: int  # bonds whose current result an earlier run left
    failed: tuple[str, ...]  # ids of bonds that raised (a row with their error)


def run_study(
    dataset_path: str | Path,
    out_dir: str | Path,
    *,
    config: DetectConfig,
    preprocess: PreprocessConfig,
    grasp: GraspParams,
    calib_path: str | Path | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    overwrite: bool = False,
    progress: Progress | None = None,
    crosscheck: StudyCrosscheck | None = None,
    prefetch: bool = True,
) -> StudyOutputs:
    """Study every bond of a dataset into ``out_dir`` and write the table, plots and report.

    The bonds run through the bond executor (`workbench.executor.run_bonds`): a bond whose
    result is current (same images, calibration, truth, parameters and code) is kept unless
    ``overwrite``; the rest run on ``workers`` local processes or on the Dask ``scheduler``
    (``"local"`` or ``tcp://host:port``). A bond that raises becomes a row with its error and
    the study goes on. ``calib_path`` replaces the dataset's own calibration (e.g. one solved
    from its calibration sequence). A bad dataset or calibration, or an unwritable
    ``out_dir``, stops the study before anything is written. With ``crosscheck`` every legal
    bond with a sweep is cross-checked (`workbench.study.bond.crosscheck_columns`); the sweep
    and its images are then inputs of the bond's provenance. ``prefetch=False`` decodes each
    bond's images in line rather than on a thread beside the computing (the strictly serial
    baseline of ``scripts/bench_study.py``).
    """
    dataset = read_dataset(dataset_path)
    calib_file = Path(dataset.calib if calib_path is None else calib_path)
    calib = read_calib(calib_file)
    calib.camera_pair(config.frame)
    folder = check_out_dir(out_dir)
    params = {
        **detect_params(config, preprocess),
        **config_to_dict(grasp),
        "tangent_half_arc_um": TANGENT_HALF_ARC_UM,
    }
    if crosscheck is not None:
        params["crosscheck"] = {
            **config_to_dict(crosscheck.config),
            "threshold_um": crosscheck.threshold_um,
        }

    def inputs(entry: BondEntry) -> dict[str, Path]:
        truth = {} if entry.truth is None else {"truth": entry.truth}
        sweep: dict[str, Path] = {}
        if crosscheck is not None and entry.sweep is not None:
            images = read_sweep(entry.sweep).images
            sweep = {"sweep": entry.sweep} | {
                f"sweep_{cam}_{k:02d}": Path(p)
                for cam, ps in images.items()
                for k, p in enumerate(ps)
            }
        return {**entry.images, "calib": calib_file, **truth, **sweep}

    def report(outcome: BondOutcome, done: int, to_run: int) -> None:
        if progress is not None:
            progress(outcome.id, done, to_run)

    outcomes = run_bonds(
        StudyWork(calib, config, preprocess, grasp, crosscheck),
        dataset.bonds,
        folder / "results",
        stage=STAGE,
        inputs=inputs,
        params=params,
        workers=workers,
        scheduler=scheduler,
        overwrite=overwrite,
        progress=report,
        prefetch=prefetch,
    )
    rows = [_row(o) for o in outcomes]
    reused = sum(o.status == "resumed" for o in outcomes)
    return write_study_outputs(folder, rows, title=f"Study of {dataset.name}",
                               studied=len(outcomes) - reused, reused=reused)  # fmt: skip


def _row(outcome: BondOutcome) -> dict[str, Any]:
    if outcome.error is not None:
        return {"id": outcome.id, "error": outcome.error}
    return dict(outcome.summary["row"])


def write_study_outputs(
    folder: Path, rows: list[dict[str, Any]], *, title: str, studied: int, reused: int
) -> StudyOutputs:
    """Write the table, summary, plots and report of a study's rows."""
    table = build_table(rows)
    parquet, csv = write_table(table, folder)
    summary = study_summary(table)
    summary_path = write_json(folder / "summary.json", summary)
    rows = table.to_pylist()
    plots = write_plots(rows, folder)
    page = render_report(summary, rows, plots, title=title)
    report = write_report(folder / "report.html", page)
    failed = tuple(r["id"] for r in rows if r["error"] is not None)
    return StudyOutputs(folder, parquet, csv, summary_path, report, tuple(plots), studied,
                        reused, failed)  # fmt: skip
