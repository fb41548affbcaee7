"""The calibration sequence file ``sequence.json`` (``fiberbond-sequence/1``).

See docs/calibration-sequence.md for the format.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from recon.errors import FormatError
from recon.io.calib import CAMERAS, FRAMES, read_tool_offsets_and_zoom
from recon.io.jsonfile import (
    as_array,
    as_number,
    as_str,
    check_format,
    load_json,
    require,
    write_json,
)

if TYPE_CHECKING:
    from recon.calibration.grid import GridLayout

FORMAT = "fiberbond-sequence"
MAJOR = 1
_KNOWN = {"format", "image_size", "manipulators", "target", "tool_offsets", "zoom"}


@dataclass(frozen=True)
class GridPosition:
    """One manipulator position: its sensor reading and the image of its grid in each camera."""

    reading_um: np.ndarray  # (3,) µm, the sensor reading (the grid origin) in its frame
    images: dict[str, Path]  # camera -> image path


@dataclass(frozen=True)
class ManipulatorSequence:
    """The positions a manipulator's dot grid was imaged at."""

    frame: str
    layout: GridLayout
    positions: tuple[GridPosition, ...]


@dataclass(frozen=True)
class StageTurn:
    """The test target imaged after turning the rotary stage by ``angle_rad``."""

    angle_rad: float
    images: dict[str, Path]  # camera -> image path


@dataclass(frozen=True)
class TargetSequence:
    """The test target on the sample plane: a stereo pair (for t_c) and stage turns (axis)."""

    layout: GridLayout
    frame: str  # the frame whose camera matrices triangulate the target
    pair: dict[str, Path]  # camera -> image path
    turns: tuple[StageTurn, ...]


@dataclass(frozen=True)
class CalibrationSequence:
    """Everything a calibration run images, as listed in ``sequence.json``."""

    image_size: tuple[int, int]  # (width, height) px
    manipulators: dict[str, ManipulatorSequence]
    target: TargetSequence
    tool_offsets_um: dict[str, np.ndarray] = field(default_factory=dict)  # frame -> (3,)
    zoom: float | None = None
    extra: dict[str, Any] = field(default_factory=dict)  # unknown keys, kept on rewrite
    source: Path | None = None


def read_sequence(path: str | Path) -> CalibrationSequence:
    """Read and validate ``sequence.json`` (a file, or the folder holding it).

    Every listed image must exist; paths are relative to the file's folder. Raises
    `FormatError` naming the file and key on any fault.
    """
    path = Path(path)
    if path.is_dir():
        path = path / "sequence.json"
    doc = load_json(path)
    check_format(doc, FORMAT, MAJOR, path)
    size = as_array(require(doc, "image_size", path), (2,), path, "image_size")
    if np.any(size < 1) or np.any(size != np.round(size)):
        raise FormatError(path, "expected two positive whole numbers", key="image_size")
    raw = require(doc, "manipulators", path)
    if not isinstance(raw, dict) or not raw:
        raise FormatError(path, "expected an object of frames", key="manipulators")
    manipulators = {}
    for frame, entry in raw.items():
        key = f"manipulators.{frame}"
        if frame not in FRAMES:
            raise FormatError(path, f"unknown frame; expected one of {FRAMES}", key=key)
        layout = _layout(require(entry, "grid", path, prefix=f"{key}."), path, f"{key}.grid")
        items = require(entry, "positions", path, prefix=f"{key}.")
        if not isinstance(items, list):
            raise FormatError(path, "expected an array", key=f"{key}.positions")
        positions = []
        for i, item in enumerate(items):
            pkey = f"{key}.positions[{i}]"
            reading = as_array(
                require(item, "reading_um", path, prefix=f"{pkey}."),
                (3,),
                path,
                f"{pkey}.reading_um",
            )
            images = _images(require(item, "images", path, prefix=f"{pkey}."), path, pkey)
            positions.append(GridPosition(reading_um=reading, images=images))
        manipulators[frame] = ManipulatorSequence(frame, layout, tuple(positions))
    target = _target(require(doc, "target", path), path)
    offsets, zoom = read_tool_offsets_and_zoom(doc, path)
    return CalibrationSequence(
        image_size=(int(size[0]), int(size[1])),
        manipulators=manipulators,
        target=target,
        tool_offsets_um=offsets,
        zoom=zoom,
        extra={k: v for k, v in doc.items() if k not in _KNOWN},
        source=path,
    )


def write_sequence(path: str | Path, sequence: CalibrationSequence) -> Path:
    """Write ``sequence`` as ``sequence.json``; image paths are written relative to its folder."""
    path = Path(path)
    base = path.parent

    def rel(images: dict[str, Path]) -> dict[str, str]:
        return {
            c: Path(p).resolve().relative_to(base.resolve()).as_posix() for c, p in images.items()
        }

    doc: dict[str, Any] = {
        **sequence.extra,
        "format": f"{FORMAT}/{MAJOR}",
        "image_size": list(sequence.image_size),
        "manipulators": {
            frame: {
                "grid": _layout_doc(m.layout),
                "positions": [
                    {"reading_um": p.reading_um, "images": rel(p.images)} for p in m.positions
                ],
            }
            for frame, m in sequence.manipulators.items()
        },
    }
    t = sequence.target
    doc["target"] = {
        "grid": _layout_doc(t.layout),
        "frame": t.frame,
        "pair": rel(t.pair),
        "turns": [{"angle_rad": s.angle_rad, "images": rel(s.images)} for s in t.turns],
    }
    if sequence.tool_offsets_um:
        doc["tool_offsets"] = sequence.tool_offsets_um
    if sequence.zoom is not None:
        doc["zoom"] = sequence.zoom
    return write_json(path, doc)


def _target(raw: Any, path: Path) -> TargetSequence:
    layout = _layout(require(raw, "grid", path, prefix="target."), path, "target.grid")
    frame = as_str(require(raw, "frame", path, prefix="target."), path, "target.frame")
    if frame not in FRAMES:
        raise FormatError(path, f"expected one of {FRAMES}", key="target.frame")
    pair = _images(require(raw, "pair", path, prefix="target."), path, "target.pair", direct=True)
    items = raw.get("turns") or []
    if not isinstance(items, list):
        raise FormatError(path, "expected an array", key="target.turns")
    turns = []
    for i, item in enumerate(items):
        key = f"target.turns[{i}]"
        angle = as_number(
            require(item, "angle_rad", path, prefix=f"{key}."), path, f"{key}.angle_rad"
        )
        turns.append(
            StageTurn(angle, _images(require(item, "images", path, prefix=f"{key}."), path, key))
        )
    return TargetSequence(layout=layout, frame=frame, pair=pair, turns=tuple(turns))


def _images(raw: Any, path: Path, key: str, *, direct: bool = False) -> dict[str, Path]:
    key = key if direct else f"{key}.images"
    if not isinstance(raw, dict):
        raise FormatError(path, "expected an object of cameras", key=key)
    images = {}
    for cam in CAMERAS:
        name = as_str(require(raw, cam, path, prefix=f"{key}."), path, f"{key}.{cam}")
        image = path.parent / name
        if not image.is_file():
            raise FormatError(path, f"image {name!r} does not exist", key=f"{key}.{cam}")
        images[cam] = image
    return images


def _layout(raw: Any, path: Path, key: str) -> GridLayout:
    # Imported here: recon.calibration reads sequences through this module.
    from recon.calibration.grid import GridLayout

    if not isinstance(raw, dict):
        raise FormatError(path, "expected an object", key=key)
    counts = []
    for name in ("n_x", "n_y"):
        value = require(raw, name, path, prefix=f"{key}.")
        if isinstance(value, bool) or not isinstance(value, int) or value < 2:
            raise FormatError(
                path, f"expected a whole number >= 2, got {value!r}", key=f"{key}.{name}"
            )
        counts.append(value)
    sizes = []
    for name in ("pitch_um", "dot_diameter_um", "origin_diameter_um"):
        value = as_number(require(raw, name, path, prefix=f"{key}."), path, f"{key}.{name}")
        if value <= 0:
            raise FormatError(path, "expected a positive number", key=f"{key}.{name}")
        sizes.append(value)
    return GridLayout(counts[0], counts[1], *sizes)


def _layout_doc(layout: GridLayout) -> dict[str, Any]:
    return {
        "n_x": layout.n_x,
        "n_y": layout.n_y,
        "pitch_um": layout.pitch_um,
        "dot_diameter_um": layout.dot_diameter_um,
        "origin_diameter_um": layout.origin_diameter_um,
    }
