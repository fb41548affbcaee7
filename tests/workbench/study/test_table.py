"""The table's schema: documented column by column, types kept through parquet and CSV."""

from pathlib import Path

import pyarrow.csv as pa_csv
import pytest

from workbench.study.table import COLUMNS, build_table, read_table, write_table

ROOT = Path(__file__).resolve().parents[3]


def test_every_column_is_documented_with_its_unit_and_definition():
    doc = (ROOT / "docs" / "formats.md").read_text(encoding="utf-8")
    for c in COLUMNS:
        assert f"| `{c.name}` | {c.kind} | {c.unit or '-'} | {c.definition} |" in doc, c.name


def test_rows_round_trip_through_parquet_and_csv_with_nulls_typed(tmp_path):
    rows = [
        {"id": "b1", "legal": True, "graspable": True, "crossing_angle_deg": 41.5, "T_star": 57},
        {"id": "b2", "error": "c1.png: unreadable"},
    ]
    parquet, csv = write_table(build_table(rows), tmp_path)
    back = read_table(parquet).to_pylist()
    assert back[0]["crossing_angle_deg"] == 41.5 and back[0]["T_star"] == 57
    assert back[1]["legal"] is None and back[1]["error"] == "c1.png: unreadable"
    assert pa_csv.read_csv(csv).num_rows == 2
    with pytest.raises(ValueError, match="unknown columns"):
        build_table([{"id": "b3", "crossing_angle": 3.0}])
