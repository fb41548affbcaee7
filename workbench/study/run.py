"""The study stage: every bond of a dataset studied, then the table, summary, plots and report.

Layout of a study folder ``DIR``:
``results/<id>.json`` (``fiberbond-detect/1``), ``rows/<id>.json`` (the bond's table row,
``fiberbond-study-row/1``, also written for a bond that failed), ``bonds.parquet``,
``bonds.csv``, ``summary.json``, ``plots/*.png`` and ``report.html``.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from grasp.params import GraspParams
from recon.analyse import PreprocessConfig
from recon.detect import DetectConfig
from recon.io.calib import read_calib
from recon.io.dataset import read_dataset
from recon.io.jsonfile import Doc, write_json
from recon.io.result import write_result
from workbench.study.bond import BondOutcome, StudySetup, study_bond
from workbench.study.plots import write_plots
from workbench.study.report import render_report, write_report
from workbench.study.summary import study_summary
from workbench.study.table import NAMES, build_table, write_table

logger = logging.getLogger("fiberbond.study")

ROW_FORMAT = "fiberbond-study-row"
ROW_MAJOR = 1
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
    studied: int  # bonds computed by this run
    reused: int  # bonds whose finished row an earlier run left
    failed: tuple[str, ...]  # ids of bonds that raised (a row with their error)


def write_row(path: str | Path, row: dict[str, Any]) -> Path:
    """Write one bond's table row (``fiberbond-study-row/1``) atomically."""
    return write_json(path, {"format": f"{ROW_FORMAT}/{ROW_MAJOR}", "row": row})


def read_row(path: str | Path) -> dict[str, Any]:
    """Read one bond's table row; `FormatError` naming the file for an unknown column."""
    doc = Doc.load(path, ROW_FORMAT, ROW_MAJOR)
    row = doc.sub("row")
    if not row.has("id"):
        raise row.error("expected the bond's id")
    unknown = sorted(set(row.extra(NAMES)))
    if unknown:
        raise doc.error(f"unknown columns {unknown}", "row")
    return dict(doc.get("row"))


def save_outcome(folder: Path, outcome: BondOutcome) -> None:
    """Write a bond's result (or remove a stale one when it failed), then its row, last."""
    result_path = folder / "results" / f"{outcome.id}.json"
    if outcome.result is None:
        result_path.unlink(missing_ok=True)
    else:
        write_result(result_path, outcome.result)
    write_row(folder / "rows" / f"{outcome.id}.json", outcome.row)


def run_study(
    dataset_path: str | Path,
    out_dir: str | Path,
    *,
    config: DetectConfig,
    preprocess: PreprocessConfig,
    grasp: GraspParams,
    calib_path: str | Path | None = None,
    progress: Progress | None = None,
) -> StudyOutputs:
    """Study every bond of a dataset into ``out_dir`` and write the table, plots and report.

    A bond whose row an earlier run wrote is not redone; a bond that raises becomes a row with
    its error and the study goes on. ``calib_path`` replaces the dataset's own calibration
    (e.g. one solved from its calibration sequence). A bad dataset or calibration stops the
    study before anything is written.
    """
    dataset = read_dataset(dataset_path)
    calib = Path(dataset.calib if calib_path is None else calib_path)
    read_calib(calib).camera_pair(config.frame)
    setup = StudySetup(calib=calib, config=config, preprocess=preprocess, grasp=grasp)
    folder = Path(out_dir)
    rows_dir = folder / "rows"
    todo = [e for e in dataset.bonds if not (rows_dir / f"{e.id}.json").is_file()]
    reused = len(dataset.bonds) - len(todo)
    if reused:
        logger.info("%d of %d bonds already studied", reused, len(dataset.bonds))
    for done, entry in enumerate(todo, start=1):
        save_outcome(folder, study_bond(entry, setup))
        if progress is not None:
            progress(entry.id, done, len(todo))
    rows = [read_row(rows_dir / f"{e.id}.json") for e in dataset.bonds]
    return write_study_outputs(
        folder, rows, title=f"Study of {dataset.name}", studied=len(todo), reused=reused
    )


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
    return StudyOutputs(
        folder, parquet, csv, summary_path, report, tuple(plots), studied, reused, failed
    )
