"""The dataset index ``dataset.json`` (``fiberbond-dataset/1``): bonds, images, truth, calib."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from recon.errors import FormatError
from recon.io.calib import CAMERAS
from recon.io.jsonfile import as_str, check_format, load_json, require, write_json

FORMAT = "fiberbond-dataset"
MAJOR = 1


@dataclass(frozen=True)
class BondEntry:
    """One bond of a dataset; every path is resolved against the dataset's folder."""

    id: str
    images: dict[str, Path]  # camera ("C1", "C2") -> image path
    truth: Path | None = None
    sweep: Path | None = None
    extra: dict[str, Any] = field(default_factory=dict)  # unknown keys, kept on rewrite


@dataclass(frozen=True)
class Dataset:
    """A set of bonds imaged with one calibration."""

    name: str
    calib: Path
    bonds: tuple[BondEntry, ...]
    extra: dict[str, Any] = field(default_factory=dict)
    source: Path | None = None

    def bond(self, bond_id: str) -> BondEntry:
        """Return the bond with ``bond_id``; `KeyError` if there is none."""
        for entry in self.bonds:
            if entry.id == bond_id:
                return entry
        raise KeyError(bond_id)


def read_dataset(path: str | Path) -> Dataset:
    """Read and validate ``dataset.json``; every named file must exist.

    Raises
    ------
    FormatError
        Naming the file and the key (e.g. ``bonds[2].images.C1``) of the first fault.
    """
    path = Path(path)
    doc = load_json(path)
    check_format(doc, FORMAT, MAJOR, path)
    folder = path.parent
    name = as_str(require(doc, "name", path), path, "name")
    calib = _existing(folder, require(doc, "calib", path), path, "calib")
    raw_bonds = require(doc, "bonds", path)
    if not isinstance(raw_bonds, list):
        raise FormatError(path, "expected a list of bonds", key="bonds")
    bonds = []
    seen: set[str] = set()
    for i, raw in enumerate(raw_bonds):
        prefix = f"bonds[{i}]."
        bond_id = as_str(require(raw, "id", path, prefix=prefix), path, prefix + "id")
        if bond_id in seen:
            raise FormatError(path, f"duplicate bond id {bond_id!r}", key=prefix + "id")
        seen.add(bond_id)
        raw_images = require(raw, "images", path, prefix=prefix)
        images = {
            cam: _existing(
                folder,
                require(raw_images, cam, path, prefix=prefix + "images."),
                path,
                f"{prefix}images.{cam}",
            )
            for cam in CAMERAS
        }
        optional = {
            key: None if raw.get(key) is None else _existing(folder, raw[key], path, prefix + key)
            for key in ("truth", "sweep")
        }
        bonds.append(
            BondEntry(
                id=bond_id,
                images=images,
                truth=optional["truth"],
                sweep=optional["sweep"],
                extra={k: v for k, v in raw.items() if k not in {"id", "images", "truth", "sweep"}},
            )
        )
    return Dataset(
        name=name,
        calib=calib,
        bonds=tuple(bonds),
        extra={k: v for k, v in doc.items() if k not in {"format", "name", "calib", "bonds"}},
        source=path,
    )


def write_dataset(path: str | Path, dataset: Dataset) -> Path:
    """Write ``dataset`` as ``dataset.json`` with paths relative to its folder."""
    path = Path(path)
    folder = path.parent.resolve()

    def rel(p: Path) -> str:
        return Path(os.path.relpath(Path(p).resolve(), folder)).as_posix()

    bonds = []
    for entry in dataset.bonds:
        raw: dict[str, Any] = {
            **entry.extra,
            "id": entry.id,
            "images": {cam: rel(entry.images[cam]) for cam in CAMERAS},
        }
        if entry.truth is not None:
            raw["truth"] = rel(entry.truth)
        if entry.sweep is not None:
            raw["sweep"] = rel(entry.sweep)
        bonds.append(raw)
    doc = {
        **dataset.extra,
        "format": f"{FORMAT}/{MAJOR}",
        "name": dataset.name,
        "calib": rel(dataset.calib),
        "bonds": bonds,
    }
    return write_json(path, doc)


def _existing(folder: Path, name: Any, path: Path, key: str) -> Path:
    name = as_str(name, path, key)
    target = folder / name
    if not target.is_file():
        raise FormatError(path, f"names a file that does not exist: {name}", key=key)
    return target
