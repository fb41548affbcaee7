"""The sweep stage: a study's reconstructions re-planned over a grid of grasp parameters.

Writes ``DIR/sweep.parquet`` and ``DIR/sweep.csv`` (one row per combination) and
``DIR/plots/yield_vs_error_rate.png``; the study it reuses (or runs) is ``DIR/study`` unless
another study folder is given.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import pyarrow as pa
import pyarrow.csv as pa_csv
import pyarrow.parquet as pq

from grasp.params import GraspParams
from recon.errors import InputError
from recon.io.atomic import replace_atomically
from recon.io.calib import read_calib
from recon.io.dataset import read_dataset
from recon.io.result import read_result
from recon.io.truth import read_truth
from recon.polyline import match_to_truth
from recon.types import Fibers3D
from workbench.study.plots import write_sweep_plot
from workbench.study.sweep import (
    SweepBond,
    SweepRow,
    grid_params,
    sweep_combination,
    sweep_records,
)
from workbench.study.table import read_table

logger = logging.getLogger("fiberbond.study.sweep")


@dataclass(frozen=True)
class SweepOutputs:
    """Where the sweep put its table and plot, and its rows."""

    parquet: Path
    csv: Path
    plot: Path | None  # None without truth (no error rates to plot)
    rows: tuple[SweepRow, ...]


def load_sweep_bonds(dataset_path: str | Path, study_dir: str | Path) -> list[SweepBond]:
    """The legal bonds of a study (its table and results), with the dataset's truth.

    Raises
    ------
    InputError
        The study has no table, or a legal bond of its table has no result (run the study
        on this dataset first).
    """
    dataset = read_dataset(dataset_path)
    study = Path(study_dir)
    table = study / "bonds.parquet"
    if not table.is_file():
        raise InputError(table, "no study table here: run the study first")
    legal = {r["id"] for r in read_table(table).to_pylist() if r["legal"]}
    bonds = []
    for entry in dataset.bonds:
        if entry.id not in legal:
            continue
        result = read_result(study / "results" / f"{entry.id}.json")
        if result.fibers_um is None or result.bond_point_um is None:
            continue
        fibers = Fibers3D(result.frame, result.fibers_um["A"], result.fibers_um["B"],
                          result.bond_point_um)  # fmt: skip
        true_fibers = true_names = true_bond = None
        if entry.truth is not None:
            truth = read_truth(entry.truth)
            if truth.legal:
                true_fibers = {n: truth.fibers[n].centerline_um for n in ("A", "B")}
                true_names = match_to_truth(result.fibers_um, true_fibers).names
                true_bond = truth.bond_point_um
        bonds.append(SweepBond(entry.id, fibers, true_fibers, true_names, true_bond,
                               entry.truth is not None))  # fmt: skip
    return bonds


def run_sweep(
    dataset_path: str | Path,
    study_dir: str | Path,
    out_dir: str | Path,
    grid: Mapping[str, Sequence[float]],
    *,
    base: GraspParams,
    calib_path: str | Path | None = None,
) -> SweepOutputs:
    """Re-plan the study's legal bonds for every grid combination; write the table and plot."""
    dataset = read_dataset(dataset_path)
    calib = read_calib(dataset.calib if calib_path is None else calib_path)
    bonds = load_sweep_bonds(dataset_path, study_dir)
    combos = grid_params(grid, base)
    if GraspParams() not in combos:
        combos.append(GraspParams())  # Table I, the reference every plot highlights
    rows = []
    for i, params in enumerate(combos, start=1):
        rows.append(sweep_combination(bonds, params, calib))
        logger.info("combination %d/%d: yield %s", i, len(combos), rows[-1].yield_)
    table = pa.Table.from_pylist(sweep_records(rows))
    out = Path(out_dir)
    parquet = replace_atomically(out / "sweep.parquet", lambda p: pq.write_table(table, p))
    csv = replace_atomically(out / "sweep.csv", lambda p: pa_csv.write_csv(table, p))
    plot = None
    if any(r.error_rate is not None for r in rows):
        plot = write_sweep_plot(sweep_records(rows), list(grid), out / "plots")
    return SweepOutputs(parquet, csv, plot, tuple(rows))
