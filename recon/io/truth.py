"""The ground-truth file ``truth.json`` (``fiberbond-truth/1``): true centerlines of a bond."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from recon.io.calib import FRAMES
from recon.io.jsonfile import Doc, write_json

FORMAT = "fiberbond-truth"
MAJOR = 1
MAX_SPACING_UM = 5.0
TRUTH_FRAMES = (*FRAMES, "stage")
_SPACING_SLACK_UM = 1e-6
_KNOWN = {"format", "frame", "fibers", "top", "bond_point", "legal", "graspable", "case"}


class FiberTruth(NamedTuple):
    """One true fibre: its mid-thickness centre line end to end, and its width."""

    centerline_um: np.ndarray  # (N, 3) µm in the truth's frame, points <= 5 µm apart
    width_um: float


@dataclass(frozen=True)
class Truth:
    """The true geometry of one bond in ``frame``.

    ``bond_point_um`` is the point midway between the centerlines of A and B at their closest
    approach (for the synthetic bonds; a hand annotation may define it otherwise).
    """

    frame: str
    fibers: dict[str, FiberTruth]  # name -> fibre; holds "A" and "B", maybe "C", ...
    top: str  # the fibre lying over the other at the crossing
    bond_point_um: np.ndarray  # (3,) µm
    legal: bool
    graspable: bool | None
    case: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)  # unknown keys, kept on rewrite
    source: Path | None = None


def read_truth(path: str | Path) -> Truth:
    """Read and validate ``truth.json``; raise `FormatError` naming the key on any fault."""
    doc = Doc.load(path, FORMAT, MAJOR)
    raw = doc.sub("fibers")
    for name in ("A", "B"):
        raw.get(name)
    fibers = {}
    for name, entry in raw.items():
        line = entry.array("centerline", (None, 3), min_len=2)
        gap = float(np.linalg.norm(np.diff(line, axis=0), axis=1).max())
        if gap > MAX_SPACING_UM + _SPACING_SLACK_UM:
            raise entry.error(
                f"points must be at most {MAX_SPACING_UM} µm apart, found a gap of {gap:.3f} µm",
                "centerline",
            )
        fibers[name] = FiberTruth(line, entry.number("width_um", above=0))
    top = doc.str("top")
    if top not in fibers:
        raise doc.error(f"names no fibre of 'fibers' ({', '.join(fibers)})", "top")
    return Truth(
        frame=doc.str("frame", choices=TRUTH_FRAMES),
        fibers=fibers,
        top=top,
        bond_point_um=doc.array("bond_point", (3,)),
        legal=doc.bool("legal"),
        graspable=doc.bool_or_none("graspable"),
        case=doc.str("case") if doc.has("case") else None,
        extra=doc.extra(_KNOWN),
        source=doc.path,
    )


def write_truth(path: str | Path, truth: Truth) -> Path:
    """Write ``truth`` as ``truth.json`` (``fiberbond-truth/1``)."""
    doc: dict[str, Any] = {
        **truth.extra,
        "format": f"{FORMAT}/{MAJOR}",
        "frame": truth.frame,
        "fibers": {
            name: {"centerline": fiber.centerline_um, "width_um": float(fiber.width_um)}
            for name, fiber in truth.fibers.items()
        },
        "top": truth.top,
        "bond_point": truth.bond_point_um,
        "legal": bool(truth.legal),
        "graspable": truth.graspable,
    }
    if truth.case is not None:
        doc["case"] = truth.case
    return write_json(path, doc)
