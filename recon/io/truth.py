"""The ground-truth file ``truth.json`` (``fiberbond-truth/1``): true centerlines of a bond."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from recon.errors import FormatError
from recon.io.calib import FRAMES
from recon.io.jsonfile import (
    as_array,
    as_bool_or_none,
    as_number,
    as_str,
    check_format,
    load_json,
    require,
    write_json,
)

FORMAT = "fiberbond-truth"
MAJOR = 1
MAX_SPACING_UM = 5.0
TRUTH_FRAMES = (*FRAMES, "stage")
_SPACING_SLACK_UM = 1e-6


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
    path = Path(path)
    doc = load_json(path)
    check_format(doc, FORMAT, MAJOR, path)
    frame = as_str(require(doc, "frame", path), path, "frame")
    if frame not in TRUTH_FRAMES:
        raise FormatError(path, f"expected one of {TRUTH_FRAMES}, got {frame!r}", key="frame")
    raw = require(doc, "fibers", path)
    if not isinstance(raw, dict):
        raise FormatError(path, "expected an object of fibres", key="fibers")
    for name in ("A", "B"):
        require(raw, name, path, prefix="fibers.")
    fibers = {}
    for name, entry in raw.items():
        key = f"fibers.{name}"
        line = as_array(
            require(entry, "centerline", path, prefix=f"{key}."),
            (None, 3),
            path,
            f"{key}.centerline",
        )
        if len(line) < 2:
            raise FormatError(path, "expected at least two points", key=f"{key}.centerline")
        gap = float(np.linalg.norm(np.diff(line, axis=0), axis=1).max())
        if gap > MAX_SPACING_UM + _SPACING_SLACK_UM:
            raise FormatError(
                path,
                f"points must be at most {MAX_SPACING_UM} µm apart, found a gap of {gap:.3f} µm",
                key=f"{key}.centerline",
            )
        width = as_number(
            require(entry, "width_um", path, prefix=f"{key}."), path, f"{key}.width_um"
        )
        if width <= 0:
            raise FormatError(
                path, f"expected a positive width, got {width}", key=f"{key}.width_um"
            )
        fibers[str(name)] = FiberTruth(line, width)
    top = as_str(require(doc, "top", path), path, "top")
    if top not in fibers:
        raise FormatError(path, f"names no fibre of 'fibers' ({', '.join(fibers)})", key="top")
    bond_point = as_array(require(doc, "bond_point", path), (3,), path, "bond_point")
    legal = require(doc, "legal", path)
    if not isinstance(legal, bool):
        raise FormatError(path, f"expected true or false, got {legal!r}", key="legal")
    graspable = as_bool_or_none(require(doc, "graspable", path), path, "graspable")
    case = None if doc.get("case") is None else as_str(doc["case"], path, "case")
    known = {"format", "frame", "fibers", "top", "bond_point", "legal", "graspable", "case"}
    return Truth(
        frame=frame,
        fibers=fibers,
        top=top,
        bond_point_um=bond_point,
        legal=legal,
        graspable=graspable,
        case=case,
        extra={k: v for k, v in doc.items() if k not in known},
        source=path,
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
