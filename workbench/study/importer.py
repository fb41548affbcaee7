"""Captured image pairs into a ``fiberbond-dataset/1``, so real captures enter the studies.

Pairs are found by name in a folder (``<id>_C1.png`` and ``<id>_C2.png``, or ``.tif`` /
``.tiff``; the camera tag is case-insensitive) or listed in a CSV with the header
``id,C1,C2`` (paths relative to the CSV's folder). Each image is checked against the
calibration's ``image_size`` before anything is written, and written as an 8-bit PNG
``DIR/images/<id>/c1.png``: the pipeline reads 8-bit images, so a 16-bit image is scaled by
one fixed factor for the whole dataset, ``2 ** (bits - 8)`` for images with ``bits``
significant bits (16 by default, 12 for a 12-bit camera writing 16-bit files), rounding down;
a value above the range is an error, not clipped. One factor for every image keeps Table I's
grey-level thresholds meaning the same on every bond (a per-image stretch would not).
"""

from __future__ import annotations

import csv
import re
import shutil
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from PIL import Image, UnidentifiedImageError

from recon.errors import FormatError, ImageError, InputError
from recon.io.calib import read_calib
from recon.io.dataset import BondEntry, Dataset, bond_id_problem, write_dataset
from recon.io.images import write_png

PAIR_NAME = re.compile(r"^(?P<id>.+)_(?P<camera>C[12])\.(?:png|tiff?)$", re.IGNORECASE)
CSV_COLUMNS = ("id", "C1", "C2")


@dataclass(frozen=True)
class CapturedPair:
    """One bond's two captured images."""

    id: str
    c1: Path
    c2: Path


def find_pairs(folder: str | Path) -> list[CapturedPair]:
    """The image pairs of a folder named ``<id>_C1.<ext>`` / ``<id>_C2.<ext>``, sorted by id.

    Raises
    ------
    InputError
        An image has no partner, or one id has two images for the same camera.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(folder, "expected a folder of <id>_C1.png / <id>_C2.png images")
    found: dict[str, dict[str, Path]] = {}
    for path in sorted(folder.iterdir()):
        match = PAIR_NAME.match(path.name)
        if match is None or not path.is_file():
            continue
        cameras = found.setdefault(match["id"], {})
        camera = match["camera"].upper()
        if camera in cameras:
            raise InputError(
                path,
                f"a second {camera} image for bond {match['id']!r} (also {cameras[camera].name})",
            )
        cameras[camera] = path
    pairs = []
    for bond_id, cameras in sorted(found.items()):
        for camera in ("C1", "C2"):
            if camera not in cameras:
                other = next(iter(cameras.values()))
                raise InputError(other, f"bond {bond_id!r} has no {camera} image beside it")
        pairs.append(CapturedPair(bond_id, cameras["C1"], cameras["C2"]))
    if not pairs:
        raise InputError(folder, "no image pairs named <id>_C1.png / <id>_C2.png (or .tif)")
    return pairs


def read_pairs_csv(path: str | Path) -> list[CapturedPair]:
    """The pairs listed in a CSV with the header ``id,C1,C2`` (paths relative to its folder)."""
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8") as handle:
            reader = csv.DictReader(handle)
            if tuple(reader.fieldnames or ()) != CSV_COLUMNS:
                raise FormatError(
                    path,
                    f"expected the header {','.join(CSV_COLUMNS)}, got "
                    f"{','.join(reader.fieldnames or ())}",
                )
            rows = list(reader)
    except FileNotFoundError:
        raise FormatError(path, "file does not exist") from None
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise FormatError(path, f"cannot be read as CSV: {exc}") from None
    pairs = []
    for line, row in enumerate(rows, start=2):
        if any(not row.get(k) for k in CSV_COLUMNS):
            raise FormatError(path, f"line {line}: expected an id and two image paths")
        pairs.append(CapturedPair(row["id"], path.parent / row["C1"], path.parent / row["C2"]))
    return pairs


def to_8bit(image: np.ndarray, *, bits: int, path: Path) -> np.ndarray:
    """An 8-bit image: 8-bit as is, 16-bit divided by ``2 ** (bits - 8)`` (rounding down)."""
    if image.dtype == np.uint8:
        return image
    if image.dtype != np.uint16:
        raise ImageError(path, f"expected 8- or 16-bit greyscale, got {image.dtype}")
    if not 8 <= bits <= 16:
        raise InputError(None, f"expected 8 to 16 significant bits, got {bits}", key="--bits")
    top = int(image.max())
    if top >= 2**bits:
        raise ImageError(
            path,
            f"a value of {top} does not fit {bits} significant bits "
            "(pass --bits 16, or the camera's bit depth)",
        )
    return (image >> (bits - 8)).astype(np.uint8)


def _image_size(path: Path) -> tuple[int, int]:
    """(width, height) from the file's header, without decoding it."""
    if not path.is_file():
        raise ImageError(path, "image file does not exist")
    try:
        with Image.open(path) as im:
            if im.format not in ("PNG", "TIFF"):
                raise ImageError(path, f"expected a PNG or TIFF image, got {im.format}")
            return im.size
    except UnidentifiedImageError:
        raise ImageError(path, "not a readable PNG or TIFF image") from None
    except OSError as exc:
        raise ImageError(path, f"unreadable image: {exc}") from None


def _read_capture(path: Path, *, bits: int) -> np.ndarray:
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise ImageError(path, "unreadable or truncated image")
    if image.ndim != 2:
        raise ImageError(path, f"expected a greyscale image, got {image.shape[2]} channels")
    return to_8bit(image, bits=bits, path=path)


def import_dataset(
    pairs: list[CapturedPair],
    calib_path: str | Path,
    out_dir: str | Path,
    *,
    name: str,
    bits: int = 16,
) -> Path:
    """Write ``out_dir/dataset.json`` with the pairs as 8-bit PNGs and a copy of the calibration.

    Every id, and every image's size against the calibration's ``image_size`` (from its
    header), is checked before anything is written.

    Raises
    ------
    InputError
        An id is not a bond id (`recon.io.dataset.bond_id_problem`) or repeats another
        ignoring case; an image is missing, unreadable, of another size than the
        calibration's, or does not fit ``bits``.
    """
    calib = read_calib(calib_path)
    width, height = calib.image_size
    seen: dict[str, str] = {}
    for pair in pairs:
        problem = bond_id_problem(pair.id)
        if problem is not None:
            raise InputError(pair.c1, problem)
        if pair.id.lower() in seen:
            raise InputError(pair.c1, f"bond id {pair.id!r} repeats {seen[pair.id.lower()]!r}")
        seen[pair.id.lower()] = pair.id
        for path in (pair.c1, pair.c2):
            size = _image_size(path)
            if size != (width, height):
                raise ImageError(
                    path,
                    f"is {size[0]}x{size[1]} px; the calibration "
                    f"{Path(calib_path).name} has image_size {width}x{height}",
                )
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    calib_copy = out / "calib.json"
    if Path(calib_path).resolve() != calib_copy.resolve():
        shutil.copyfile(calib_path, calib_copy)
    entries = []
    for pair in pairs:
        images = {}
        for camera, path in (("C1", pair.c1), ("C2", pair.c2)):
            target = out / "images" / pair.id / f"{camera.lower()}.png"
            write_png(target, _read_capture(path, bits=bits))
            images[camera] = target
        entries.append(BondEntry(id=pair.id, images=images))
    dataset = Dataset(name=name, calib=calib_copy, bonds=tuple(entries))
    return write_dataset(out / "dataset.json", dataset)
