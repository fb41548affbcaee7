"""The study's ``summary.json``: counts by outcome, yield, and every numeric column's spread."""

from __future__ import annotations

from typing import Any

import numpy as np
import pyarrow as pa

from workbench.study.table import COLUMNS

FORMAT = "fiberbond-study-summary/1"


def outcome(row: dict[str, Any]) -> str:
    """A bond's outcome for the counts: ``graspable``, a reason code, ``unplanned`` or ``error``."""
    if row.get("error") is not None:
        return "error"
    if row.get("graspable"):
        return "graspable"
    return row.get("reason") or "unplanned"


def study_summary(table: pa.Table) -> dict[str, Any]:
    """Counts, yield and per-column distributions of the study table.

    Yield is the fraction graspable among the legal bonds (the seed paper's conclusion);
    each numeric column gets n (non-null values), mean, std, min, quartiles and max.
    """
    rows = table.to_pylist()
    counts: dict[str, int] = {}
    for row in rows:
        key = outcome(row)
        counts[key] = counts.get(key, 0) + 1
    legal = sum(bool(r["legal"]) for r in rows)
    graspable = sum(bool(r["graspable"]) for r in rows)
    columns = {}
    for column in COLUMNS:
        if column.kind not in ("float", "int"):
            continue
        values = np.array(
            [v for v in table.column(column.name).to_pylist() if v is not None], dtype=float
        )
        columns[column.name] = _spread(values) | {"unit": column.unit}
    return {
        "format": FORMAT,
        "bonds": len(rows),
        "legal": legal,
        "graspable": graspable,
        "illegal": sum(r["legal"] is False for r in rows),
        "failed": counts.get("error", 0),
        "yield": graspable / legal if legal else None,
        "outcomes": dict(sorted(counts.items(), key=lambda kv: (-kv[1], kv[0]))),
        "columns": columns,
    }


def _spread(values: np.ndarray) -> dict[str, float | int | None]:
    if values.size == 0:
        keys = ("mean", "std", "min", "q25", "median", "q75", "max")
        return {"n": 0} | dict.fromkeys(keys)
    q = np.percentile(values, [0, 25, 50, 75, 100])
    return {
        "n": int(values.size),
        "mean": float(values.mean()),
        "std": float(values.std(ddof=1)) if values.size > 1 else 0.0,
        "min": float(q[0]),
        "q25": float(q[1]),
        "median": float(q[2]),
        "q75": float(q[3]),
        "max": float(q[4]),
    }
