"""Review decisions, ``reviews.csv``: append-only, one row per decision, the last one counts.

Columns: ``time_utc`` (ISO 8601), ``reviewer``, ``bond_id``, ``decision`` (accept, reject or
flag), ``reason`` (why a bond was rejected or flagged; may be empty) and ``comment``. A row is
written, flushed and fsynced as the decision is made, so a closed browser or a killed server
loses nothing already decided.
"""

from __future__ import annotations

import csv
import datetime as dt
import os
from dataclasses import dataclass
from pathlib import Path

from recon.errors import FormatError

COLUMNS = ("time_utc", "reviewer", "bond_id", "decision", "reason", "comment")
DECISIONS = ("accept", "reject", "flag")


@dataclass(frozen=True)
class Decision:
    """One reviewer's verdict on one bond."""

    time_utc: str
    reviewer: str
    bond_id: str
    decision: str  # one of DECISIONS
    reason: str
    comment: str


def append_decision(
    path: Path, *, reviewer: str, bond_id: str, decision: str, reason: str = "", comment: str = ""
) -> Decision:
    """Append one decision to ``reviews.csv`` (created with its header) and fsync it."""
    if decision not in DECISIONS:
        raise ValueError(f"decision must be one of {DECISIONS}, got {decision!r}")
    if not reviewer.strip():
        raise ValueError("a decision needs the reviewer's name")
    row = Decision(
        dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        reviewer.strip(), bond_id, decision, reason.strip(), comment.strip(),
    )  # fmt: skip
    new = not path.is_file() or path.stat().st_size == 0
    with path.open("a", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        if new:
            writer.writerow(COLUMNS)
        writer.writerow([getattr(row, c) for c in COLUMNS])
        handle.flush()
        os.fsync(handle.fileno())
    return row


def read_decisions(path: Path) -> list[Decision]:
    """Every decision of ``reviews.csv`` in file order ([] when there is no file).

    Raises
    ------
    FormatError
        The header is not `COLUMNS`, or a row has another number of fields or an unknown
        decision (naming the line).
    """
    if not path.is_file():
        return []
    with path.open(newline="", encoding="utf-8") as handle:
        rows = list(csv.reader(handle))
    if not rows:
        return []
    if tuple(rows[0]) != COLUMNS:
        raise FormatError(path, f"expected the header {','.join(COLUMNS)}", key="line 1")
    out = []
    for number, row in enumerate(rows[1:], start=2):
        if len(row) != len(COLUMNS) or row[3] not in DECISIONS:
            raise FormatError(
                path, f"expected {len(COLUMNS)} fields with a decision in {DECISIONS}",
                key=f"line {number}",
            )  # fmt: skip
        out.append(Decision(*row))
    return out


def latest_decisions(path: Path) -> dict[str, Decision]:
    """The last decision per bond id."""
    return {d.bond_id: d for d in read_decisions(path)}
