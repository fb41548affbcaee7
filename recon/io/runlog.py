"""The rig run log ``log.jsonl`` (``fiberbond-runlog/1``): append-only JSON lines, fsynced.

One JSON object per line, each with ``event`` and ``t_s`` (simulated or real seconds since the
run started); the first record is ``start`` (format, configuration, versions), a complete run
ends with ``end``. Every record is flushed and fsynced before the next step, so a killed run
leaves a log that ends at its last completed step. Format: docs/formats.md.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from recon.errors import FormatError
from recon.io.jsonfile import Doc, check_format

FORMAT = "fiberbond-runlog"
MAJOR = 1


class RunLogWriter:
    """Append records to a run log, each flushed and fsynced (``fsync=False`` only for tests).

    The file must not exist: a run log is never rewritten.
    """

    def __init__(self, path: str | Path, *, fsync: bool = True) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = self.path.open("x", encoding="utf-8")
        self._fsync = fsync

    def write(self, event: str, t_s: float, **fields: Any) -> None:
        """Append one record ``{"event": event, "t_s": t_s, **fields}``."""
        record = {"event": event, "t_s": round(float(t_s), 6), **fields}
        self._file.write(json.dumps(record, allow_nan=False, default=_numpy) + "\n")
        self._file.flush()
        if self._fsync:
            os.fsync(self._file.fileno())

    def close(self) -> None:
        """Close the file (every record is already on disk)."""
        self._file.close()

    def __enter__(self) -> RunLogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass(frozen=True)
class RunLog:
    """A run log as read back."""

    path: Path
    records: tuple[dict[str, Any], ...]
    complete: bool
    """True when the log ends with its ``end`` record."""
    torn_tail: bool
    """True when the last line was cut off mid-write (a killed run) and was left out."""

    @property
    def start(self) -> dict[str, Any]:
        """The ``start`` record (configuration and versions)."""
        return self.records[0]

    def events(self, name: str) -> list[dict[str, Any]]:
        """Every record of event ``name``, in order."""
        return [r for r in self.records if r["event"] == name]

    @property
    def last_step(self) -> str | None:
        """The name of the last ``step`` record that completed, if any."""
        done = [r["step"] for r in self.records if r["event"] == "step" and r.get("done")]
        return done[-1] if done else None

    def describe(self) -> str:
        """One line saying how the run ended (for a person reading a killed run's log)."""
        if self.complete:
            return f"{self.path}: complete, outcome {self.records[-1].get('outcome')!r}"
        step = self.last_step or "none"
        tail = " (its last line was cut off)" if self.torn_tail else ""
        last = self.records[-1]
        pull = " during the pull, which cannot be resumed" if self._in_pull() else ""
        return (
            f"{self.path}: INCOMPLETE, last completed step {step!r}, last record "
            f"{last['event']!r} at t = {last['t_s']} s{pull}{tail}"
        )

    def _in_pull(self) -> bool:
        pulls = [i for i, r in enumerate(self.records) if r["event"] == "pull"]
        done = [i for i, r in enumerate(self.records)
                if r["event"] == "step" and r.get("step") == "pull" and r.get("done")]  # fmt: skip
        return bool(pulls) and not done


def read_run_log(path: str | Path) -> RunLog:
    """Read a run log; a last line cut off mid-write is left out and reported, not an error."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise FormatError(path, "file does not exist") from None
    lines = text.split("\n")
    torn = False
    if lines and lines[-1] == "":
        lines.pop()
    elif lines:
        lines.pop()  # no LF after it: the process died while writing this record
        torn = True
    records = []
    for number, line in enumerate(lines, start=1):
        try:
            record = json.loads(line)
        except json.JSONDecodeError as exc:
            raise FormatError(path, f"line {number} is not JSON: {exc.msg}") from None
        if not isinstance(record, dict) or "event" not in record or "t_s" not in record:
            raise FormatError(path, f"line {number}: expected an object with event and t_s")
        records.append(record)
    if not records or records[0]["event"] != "start":
        raise FormatError(path, "expected a 'start' record first", key="event")
    check_format(records[0], FORMAT, MAJOR, path)
    Doc(records[0], path).sub("config")
    complete = records[-1]["event"] == "end"
    return RunLog(path, tuple(records), complete, torn)


def _numpy(value: Any) -> Any:
    """Arrays and numpy scalars as plain JSON values."""
    if isinstance(value, np.ndarray | np.generic):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def start_record(config: Mapping[str, Any], versions: Mapping[str, str]) -> dict[str, Any]:
    """The fields of the ``start`` record."""
    return {"format": f"{FORMAT}/{MAJOR}", "config": dict(config), "versions": dict(versions)}
