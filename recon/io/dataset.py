"""The dataset index ``dataset.json`` (``fiberbond-dataset/1``): bonds, images, truth, calib."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from recon.io.calib import CAMERAS
from recon.io.jsonfile import Doc, relative_path, write_json

FORMAT = "fiberbond-dataset"
MAJOR = 1


#: What a bond id may be (docs/formats.md): a safe file name, since results are
#: ``OUT/<id>.json``. No separators, so an id cannot leave ``OUT``.
BOND_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")
#: Ids that would alias the files a dataset run writes beside the results.
RESERVED_IDS = ("summary",)
_KNOWN = {"format", "name", "calib", "bonds", "flat_field"}
_KNOWN_BOND = {"id", "images", "truth", "sweep"}


@dataclass(frozen=True)
class FlatFieldFrames:
    """A camera's dark frame and flat frame, taken with the bonds' optics and exposure."""

    dark: Path
    flat: Path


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
    flat_field: dict[str, FlatFieldFrames] | None = None  # camera -> frames; None: not given

    def bond(self, bond_id: str) -> BondEntry:
        """Return the bond with ``bond_id``; `KeyError` if there is none."""
        for entry in self.bonds:
            if entry.id == bond_id:
                return entry
        raise KeyError(bond_id)


def bond_id_problem(bond_id: str) -> str | None:
    """Why ``bond_id`` is not a bond id (`BOND_ID`, no ``..``, not reserved), or None."""
    if BOND_ID.fullmatch(bond_id) is None:
        return f"bond id {bond_id!r} is not a safe file name ({BOND_ID.pattern})"
    if ".." in bond_id or bond_id.casefold() in RESERVED_IDS:
        return f"bond id {bond_id!r} is not allowed (no '..', not {', '.join(RESERVED_IDS)})"
    return None


def read_dataset(path: str | Path) -> Dataset:
    """Read and validate ``dataset.json``; every named file must exist.

    Bond ids must match `BOND_ID`, hold no ``..``, not be one of `RESERVED_IDS`, and be unique
    ignoring case (results on a case-insensitive file system would overwrite each other).

    Raises
    ------
    FormatError
        Naming the file and the key (e.g. ``bonds[2].images.C1``) of the first fault.
    """
    doc = Doc.load(path, FORMAT, MAJOR)
    bonds = []
    seen: dict[str, str] = {}  # case-folded id -> id
    for raw in doc.docs("bonds"):
        bond_id = raw.str("id", pattern=BOND_ID)
        problem = bond_id_problem(bond_id)
        if problem is not None:
            raise raw.error(problem, "id")
        folded = bond_id.casefold()
        if folded in seen:
            raise raw.error(
                f"duplicate bond id {bond_id!r} (ignoring case: {seen[folded]!r})", "id"
            )
        seen[folded] = bond_id
        images = raw.sub("images")
        bonds.append(
            BondEntry(
                id=bond_id,
                images={cam: images.file(cam) for cam in CAMERAS},
                truth=raw.file("truth") if raw.has("truth") else None,
                sweep=raw.file("sweep") if raw.has("sweep") else None,
                extra=raw.extra(_KNOWN_BOND),
            )
        )
    return Dataset(
        name=doc.str("name"),
        calib=doc.file("calib"),
        bonds=tuple(bonds),
        extra=doc.extra(_KNOWN),
        source=doc.path,
        flat_field=flat_field_frames(doc.sub("flat_field")) if doc.has("flat_field") else None,
    )


def flat_field_frames(doc: Doc) -> dict[str, FlatFieldFrames]:
    """The ``flat_field`` object of a dataset or calibration sequence: camera -> frames."""
    cameras = doc.names(CAMERAS, what="camera")
    if not cameras:
        raise doc.error("expected frames for at least one camera")
    return {
        cam: FlatFieldFrames(dark=doc.sub(cam).file("dark"), flat=doc.sub(cam).file("flat"))
        for cam in cameras
    }


def write_dataset(path: str | Path, dataset: Dataset) -> Path:
    """Write ``dataset`` as ``dataset.json`` with paths relative to its folder."""
    path = Path(path)
    folder = path.parent

    def rel(p: Path) -> str:
        return relative_path(p, folder)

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
    doc: dict[str, Any] = {
        **dataset.extra,
        "format": f"{FORMAT}/{MAJOR}",
        "name": dataset.name,
        "calib": rel(dataset.calib),
        "bonds": bonds,
    }
    if dataset.flat_field is not None:
        doc["flat_field"] = {
            cam: {"dark": rel(f.dark), "flat": rel(f.flat)} for cam, f in dataset.flat_field.items()
        }
    return write_json(path, doc)
