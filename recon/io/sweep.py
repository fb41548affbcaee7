"""The rotary-stage sweep file ``sweep.json`` (``fiberbond-sweep/1``)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from recon.io.calib import CAMERAS
from recon.io.jsonfile import Doc, relative_path, write_json

FORMAT = "fiberbond-sweep"
MAJOR = 1
_KNOWN = {"format", "calib", "truth", "angles_rad", "images"}


@dataclass(frozen=True)
class Sweep:
    """The bond imaged by both cameras after each stage turn; angle 0 is the stereo pair's pose."""

    calib: Path  # resolved path of calib.json
    angles_rad: np.ndarray  # (K,) counter-clockwise seen from above
    images: dict[str, tuple[Path, ...]]  # camera -> K resolved image paths
    truth: Path | None = None
    extra: dict[str, Any] = field(default_factory=dict)


def read_sweep(path: str | Path) -> Sweep:
    """Read and validate ``sweep.json``: paths resolved against its folder and checked to exist."""
    doc = Doc.load(path, FORMAT, MAJOR)
    angles = doc.array("angles_rad", (None,), min_len=1)
    images = doc.sub("images")
    return Sweep(
        calib=doc.file("calib"),
        angles_rad=angles,
        images={cam: images.files(cam, length=angles.size) for cam in CAMERAS},
        truth=doc.file("truth") if doc.has("truth") else None,
        extra=doc.extra(_KNOWN),
    )


def write_sweep(path: str | Path, sweep: Sweep) -> Path:
    """Write ``sweep`` as ``sweep.json`` with paths relative to its folder."""
    folder = Path(path).parent

    def rel(p: Path) -> str:
        return relative_path(p, folder)

    doc: dict[str, Any] = {
        **sweep.extra,
        "format": f"{FORMAT}/{MAJOR}",
        "calib": rel(sweep.calib),
        "angles_rad": sweep.angles_rad,
        "images": {cam: [rel(p) for p in sweep.images[cam]] for cam in CAMERAS},
    }
    if sweep.truth is not None:
        doc["truth"] = rel(sweep.truth)
    return write_json(path, doc)
