"""The study's tidy table: one row per bond, its schema, and its parquet and CSV files."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import pyarrow as pa
import pyarrow.csv as pa_csv
import pyarrow.parquet as pq

from recon.io.atomic import replace_atomically

Kind = Literal["string", "bool", "int", "float"]
_ARROW = {"string": pa.string(), "bool": pa.bool_(), "int": pa.int64(), "float": pa.float64()}


@dataclass(frozen=True)
class Column:
    """One column of the table: its name, type, unit and definition (docs/formats.md)."""

    name: str
    kind: Kind
    unit: str
    definition: str


COLUMNS: tuple[Column, ...] = (
    Column("id", "string", "", "bond id from dataset.json"),
    Column("legal", "bool", "", "result.json legal; null when the bond failed"),
    Column("graspable", "bool", "", "result.json graspable"),
    Column("reason", "string", "", "result.json reason code"),
    Column("error", "string", "", "why the bond has no result (bad input, internal error)"),
    Column("fiber_a_length_um", "float", "µm", "arc length of A's 3D centreline, end to end"),
    Column("fiber_b_length_um", "float", "µm", "arc length of B's 3D centreline, end to end"),
    Column("fiber_a_width_um", "float", "µm", "mean width of A: 2 d - 1 px of the distance "
           "transform d of the binary image along A's 2D centreline, both views, times the "
           "camera's pixel size; samples within W of the other fibre or an end left out"),
    Column("fiber_b_width_um", "float", "µm", "mean width of B, as for A"),
    Column("fiber_a_width_std_um", "float", "µm", "standard deviation of A's width samples"),
    Column("fiber_b_width_std_um", "float", "µm", "standard deviation of B's width samples"),
    Column("fiber_a_curl", "float", "1", "A's contour length over its end-to-end distance, "
           "minus one (0 for a straight fibre)"),
    Column("fiber_b_curl", "float", "1", "B's curl, as for A"),
    Column("crossing_angle_deg", "float", "deg", "acute angle in frame N's xy plane between "
           "the fibres' tangents at the bond point, each the chord over ±50 µm of arc"),
    Column("bond_height_um", "float", "µm", "at the bond point's xy, the z of the upper "
           "fibre's centreline minus the lower one's"),
    Column("free_length_a1_um", "float", "µm", "arc length along A from the bond point to "
           "A's first point"),
    Column("free_length_a2_um", "float", "µm", "... to A's last point"),
    Column("free_length_b1_um", "float", "µm", "arc length along B from the bond point to "
           "B's first point"),
    Column("free_length_b2_um", "float", "µm", "... to B's last point"),
    Column("summed_distance_um", "float", "µm", "the plan's summed distance (Condition 1)"),
    Column("beta1_deg", "float", "deg", "β of the north primary grasp point (Condition 5)"),
    Column("beta2_deg", "float", "deg", "β of the south primary grasp point"),
    Column("beta3_deg", "float", "deg", "β of the secondary (west) grasp point"),
    Column("alpha_deg", "float", "deg", "stage turn of Eq. (9), counter-clockwise from above"),
    Column("slack_condition_2_um", "float", "µm", "grasp.slack.condition_2_um of result.json: "
           "least distance to the bond point minus d_p (primaries) or d_s (secondary)"),
    Column("slack_condition_3_um", "float", "µm", "grasp.slack.condition_3_um: least distance "
           "to the other fibre minus d_a"),
    Column("slack_condition_4_um", "float", "µm", "grasp.slack.condition_4_um: least distance "
           "to the nearer end minus d_e"),
    Column("slack_condition_5_deg", "float", "deg", "grasp.slack.condition_5_deg: least γ "
           "minus β"),
    Column("T_star", "int", "DN", "the iterative threshold's chosen level T* in C1 (III.A)"),
    Column("T_star_c2", "int", "DN", "T* in C2"),
    Column("preprocess_s", "float", "s", "seconds of preprocessing (both views)"),
    Column("pair_s", "float", "s", "seconds of pairing"),
    Column("reconstruct_s", "float", "s", "seconds of correspondence and triangulation"),
    Column("grasp_s", "float", "s", "seconds of grasp planning"),
    Column("total_s", "float", "s", "seconds of the whole detection and plan"),
    Column("crosscheck_suspect", "bool", "", "study --crosscheck: crosscheck.json suspect "
           "(a grasp point or the bond point further than the threshold from the multi-view "
           "centrelines); null without a sweep, without --crosscheck or without a cross-check"),
    Column("crosscheck_mean_um", "float", "µm", "crosscheck.json "
           "stereo_vs_multiview_mean_um"),
    Column("crosscheck_hausdorff_um", "float", "µm", "crosscheck.json "
           "stereo_vs_multiview_hausdorff_um"),
    Column("crosscheck_grasp_point_um", "float", "µm", "crosscheck.json "
           "max_grasp_point_disagreement_um (null without a plan)"),
    Column("crosscheck_bond_point_um", "float", "µm", "crosscheck.json "
           "bond_point_disagreement_um"),
    Column("bond_height_multiview_um", "float", "µm", "crosscheck.json "
           "bond_height_multiview_um (bond_height_um measured on the multi-view centrelines)"),
    Column("crosscheck_error", "string", "", "why a legal bond with a sweep has no "
           "cross-check (too few views show the bond)"),
    Column("case", "string", "", "truth: how the bond was made (synthetic sets)"),
    Column("truth_legal", "bool", "", "truth: legal"),
    Column("truth_graspable", "bool", "", "truth: graspable on the true centrelines"),
    Column("fiber_dist_um", "float", "µm", "symmetric mean distance of the fibres to the "
           "true centrelines (as evaluation.json)"),
    Column("bond_point_err_um", "float", "µm", "distance of the bond point to the true one"),
    Column("grasp_valid", "bool", "", "the plan holds on the true fibres (grasp.validate)"),
    Column("fiber_a_length_err_um", "float", "µm", "A's length minus the true fibre's"),
    Column("fiber_b_length_err_um", "float", "µm", "B's length minus the true fibre's"),
    Column("fiber_a_width_err_um", "float", "µm", "A's width minus the truth's width_um"),
    Column("fiber_b_width_err_um", "float", "µm", "B's width minus the truth's width_um"),
    Column("fiber_a_curl_err", "float", "1", "A's curl minus the true fibre's"),
    Column("fiber_b_curl_err", "float", "1", "B's curl minus the true fibre's"),
    Column("crossing_angle_err_deg", "float", "deg", "crossing angle minus the true one"),
    Column("bond_height_err_um", "float", "µm", "bond height minus the true one"),
    Column("multiview_vs_truth_median_um", "float", "µm", "crosscheck.json "
           "multiview_vs_truth_median_um (the sweep has truth)"),
)  # fmt: skip
NAMES = tuple(c.name for c in COLUMNS)
SCHEMA = pa.schema([pa.field(c.name, _ARROW[c.kind]) for c in COLUMNS])


def build_table(rows: Iterable[Mapping[str, Any]]) -> pa.Table:
    """The rows as a table of `COLUMNS` (missing values null); unknown columns are an error."""
    rows = list(rows)
    for row in rows:
        unknown = set(row) - set(NAMES)
        if unknown:
            raise ValueError(f"bond {row.get('id')!r}: unknown columns {sorted(unknown)}")
    return pa.Table.from_pylist([{n: row.get(n) for n in NAMES} for row in rows], schema=SCHEMA)


def write_table(table: pa.Table, out_dir: str | Path) -> tuple[Path, Path]:
    """Write ``bonds.parquet`` and ``bonds.csv`` into ``out_dir`` atomically."""
    out = Path(out_dir)
    parquet = replace_atomically(out / "bonds.parquet", lambda p: pq.write_table(table, p))
    csv = replace_atomically(out / "bonds.csv", lambda p: pa_csv.write_csv(table, p))
    return parquet, csv


def read_table(path: str | Path) -> pa.Table:
    """Read ``bonds.parquet``."""
    return pq.read_table(path)
