"""Morphology accuracy of a study on a dataset with truth: median absolute error per column.

Usage: ``python scripts/eval_study.py STUDY_DIR`` where STUDY_DIR is the output of
``python -m workbench study DATASET --out STUDY_DIR`` on a dataset with truth files. Reads
``bonds.parquet`` and prints, over the bonds legal in both the truth and the result, the
median and 90th percentile of each morphology column's absolute error against the truth's
geometry (lengths and widths also relative to the true value), beside the targets.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

# (label, error column, measured column or None for an absolute error, unit, target)
ROWS = (
    ("crossing angle", "crossing_angle_err_deg", None, "deg", 2.0),
    ("length A", "fiber_a_length_err_um", "fiber_a_length_um", "%", 3.0),
    ("length B", "fiber_b_length_err_um", "fiber_b_length_um", "%", 3.0),
    ("width A", "fiber_a_width_err_um", "fiber_a_width_um", "%", 25.0),
    ("width B", "fiber_b_width_err_um", "fiber_b_width_um", "%", 25.0),
    ("curl A", "fiber_a_curl_err", None, "1", 0.02),
    ("curl B", "fiber_b_curl_err", None, "1", 0.02),
    ("bond height", "bond_height_err_um", None, "µm", 3.0),
)


def main(argv: list[str] | None = None) -> int:
    """Print the accuracy table of one study."""
    parser = argparse.ArgumentParser(description="Morphology errors of a study against truth.")
    parser.add_argument("study", type=Path, help="study folder (holds bonds.parquet)")
    args = parser.parse_args(argv)
    rows = pq.read_table(args.study / "bonds.parquet").to_pylist()
    scored = [r for r in rows if r["crossing_angle_err_deg"] is not None]
    bonds = sum(r["truth_legal"] is True for r in rows)
    print(f"{len(rows)} bonds, {bonds} legal in truth, {len(scored)} legal in both")
    print(
        f"{'column':15} {'unit':>4} {'n':>4} {'median |err|':>13} {'p90 |err|':>10} {'target':>7}"
    )
    for label, error, measured, unit, target in ROWS:
        pairs = [
            (r[error], r[measured] if measured else None) for r in scored if r[error] is not None
        ]
        if measured is None:
            values = np.abs([e for e, _ in pairs])
        else:  # relative to the true value: measured - error
            values = np.abs([100.0 * e / (m - e) for e, m in pairs])
        if values.size == 0:
            continue
        median, p90 = np.percentile(values, [50, 90])
        ok = "ok" if median <= target else "MISSED"
        print(f"{label:15} {unit:>4} {values.size:4d} {median:13.3f} {p90:10.3f} {target:7g} {ok}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
