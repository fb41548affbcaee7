"""The rotary-stage sweep file ``sweep.json`` (``fiberbond-sweep/1``)."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from recon.errors import FormatError
from recon.io.calib import CAMERAS
from recon.io.jsonfile import as_array, as_str, check_format, load_json, require, write_json

FORMAT = "fiberbond-sweep"
MAJOR = 1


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
    path = Path(path)
    doc = load_json(path)
    check_format(doc, FORMAT, MAJOR, path)
    folder = path.parent
    calib = _existing(folder, as_str(require(doc, "calib", path), path, "calib"), path, "calib")
    angles = as_array(require(doc, "angles_rad", path), (None,), path, "angles_rad")
    if angles.size == 0:
        raise FormatError(path, "expected at least one angle", key="angles_rad")
    raw_images = require(doc, "images", path)
    images = {}
    for cam in CAMERAS:
        key = f"images.{cam}"
        names = require(raw_images, cam, path, prefix="images.")
        if not isinstance(names, list) or len(names) != angles.size:
            raise FormatError(path, f"expected a list of {angles.size} image paths", key=key)
        images[cam] = tuple(
            _existing(folder, as_str(n, path, f"{key}[{i}]"), path, f"{key}[{i}]")
            for i, n in enumerate(names)
        )
    truth = None
    if doc.get("truth") is not None:
        truth = _existing(folder, as_str(doc["truth"], path, "truth"), path, "truth")
    known = {"format", "calib", "truth", "angles_rad", "images"}
    return Sweep(
        calib=calib,
        angles_rad=angles,
        images=images,
        truth=truth,
        extra={k: v for k, v in doc.items() if k not in known},
    )


def write_sweep(path: str | Path, sweep: Sweep) -> Path:
    """Write ``sweep`` as ``sweep.json`` with paths relative to its folder."""
    path = Path(path)
    folder = path.parent.resolve()

    def rel(p: Path) -> str:
        return Path(os.path.relpath(p.resolve(), folder)).as_posix()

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


def _existing(folder: Path, name: str, path: Path, key: str) -> Path:
    target = folder / name
    if not target.is_file():
        raise FormatError(path, f"names a file that does not exist: {name}", key=key)
    return target
