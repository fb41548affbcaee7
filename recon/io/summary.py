"""The dataset run's summary ``summary.json`` (``fiberbond-detect-summary/1``).

Written beside the per-bond results ``OUT/<id>.json``; a bond listed in ``errors`` has no
result file.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from recon.io.jsonfile import Doc, write_json

FORMAT = "fiberbond-detect-summary"
MAJOR = 1
_KNOWN = {
    "format", "dataset", "calib", "legal", "graspable", "illegal", "reasons", "errors", "params",
    "seconds",
}  # fmt: skip


@dataclass(frozen=True)
class DetectSummary:
    """Counts of one ``detect --dataset`` run and the bonds that had no result."""

    dataset: str  # the dataset.json run, as given
    calib: str  # the calib.json used
    legal: int
    graspable: int
    illegal: int
    reasons: dict[str, int]  # reason code -> bonds
    errors: dict[str, str]  # bond id -> error message
    params: dict[str, Any]
    seconds: float
    extra: dict[str, Any] = field(default_factory=dict)  # unknown keys, kept on rewrite


def write_summary(path: str | Path, summary: DetectSummary) -> Path:
    """Write ``summary`` as ``summary.json`` atomically."""
    return write_json(
        path,
        {
            **summary.extra,
            "format": f"{FORMAT}/{MAJOR}",
            "dataset": summary.dataset,
            "calib": summary.calib,
            "legal": summary.legal,
            "graspable": summary.graspable,
            "illegal": summary.illegal,
            "reasons": summary.reasons,
            "errors": summary.errors,
            "params": summary.params,
            "seconds": summary.seconds,
        },
    )


def read_summary(path: str | Path) -> DetectSummary:
    """Read and validate ``summary.json``; raise `FormatError` naming the key on any fault."""
    doc = Doc.load(path, FORMAT, MAJOR)
    reasons = doc.sub("reasons")
    errors = doc.sub("errors")
    return DetectSummary(
        dataset=doc.str("dataset"),
        calib=doc.str("calib"),
        legal=doc.integer("legal", min=0),
        graspable=doc.integer("graspable", min=0),
        illegal=doc.integer("illegal", min=0),
        reasons={k: reasons.integer(k, min=1) for k in reasons.value},
        errors={k: errors.str(k) for k in errors.value},
        params=dict(doc.sub("params").value),
        seconds=doc.number("seconds", min=0),
        extra=doc.extra(_KNOWN),
    )
