"""The calibration sequence file ``sequence.json`` (``fiberbond-sequence/1``).

See docs/calibration-sequence.md for the format.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from recon.io.calib import CAMERAS, FRAMES, read_image_size, read_tool_offsets_and_zoom
from recon.io.dataset import FlatFieldFrames, flat_field_frames
from recon.io.jsonfile import Doc, relative_path, write_json

if TYPE_CHECKING:
    from recon.calibration.grid import GridLayout

FORMAT = "fiberbond-sequence"
MAJOR = 1
_KNOWN = {"format", "image_size", "manipulators", "target", "tool_offsets", "zoom", "flat_field"}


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
    flat_field: dict[str, FlatFieldFrames] | None = None  # camera -> frames; None: not given


def read_sequence(path: str | Path) -> CalibrationSequence:
    """Read and validate ``sequence.json`` (a file, or the folder holding it).

    Every listed image must exist; paths are relative to the file's folder. Raises
    `FormatError` naming the file and key on any fault.
    """
    path = Path(path)
    if path.is_dir():
        path = path / "sequence.json"
    doc = Doc.load(path, FORMAT, MAJOR)
    size = read_image_size(doc)
    raw = doc.sub("manipulators")
    if not raw.value:
        raise raw.error("expected an object of frames")
    manipulators = {}
    for frame in raw.names(FRAMES, what="frame"):
        entry = raw.sub(frame)
        positions = tuple(
            GridPosition(
                reading_um=item.array("reading_um", (3,)), images=_images(item.sub("images"))
            )
            for item in entry.docs("positions")
        )
        manipulators[frame] = ManipulatorSequence(frame, _layout(entry.sub("grid")), positions)
    offsets, zoom = read_tool_offsets_and_zoom(doc)
    return CalibrationSequence(
        image_size=size,
        manipulators=manipulators,
        target=_target(doc.sub("target")),
        tool_offsets_um=offsets,
        zoom=zoom,
        extra=doc.extra(_KNOWN),
        source=path,
        flat_field=flat_field_frames(doc.sub("flat_field")) if doc.has("flat_field") else None,
    )


def write_sequence(path: str | Path, sequence: CalibrationSequence) -> Path:
    """Write ``sequence`` as ``sequence.json``; image paths are written relative to its folder."""
    path = Path(path)
    base = path.parent

    def rel(images: dict[str, Path]) -> dict[str, str]:
        return {c: relative_path(p, base) for c, p in images.items()}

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
    if sequence.flat_field is not None:
        doc["flat_field"] = {
            cam: rel({"dark": f.dark, "flat": f.flat}) for cam, f in sequence.flat_field.items()
        }
    return write_json(path, doc)


def _target(doc: Doc) -> TargetSequence:
    turns = tuple(
        StageTurn(item.number("angle_rad"), _images(item.sub("images")))
        for item in (doc.docs("turns") if doc.has("turns") else [])
    )
    return TargetSequence(
        layout=_layout(doc.sub("grid")),
        frame=doc.str("frame", choices=FRAMES),
        pair=_images(doc.sub("pair")),
        turns=turns,
    )


def _images(doc: Doc) -> dict[str, Path]:
    """One image per camera; each must exist (relative to the file's folder)."""
    return {cam: doc.file(cam) for cam in CAMERAS}


def _layout(doc: Doc) -> GridLayout:
    # Imported here: recon.calibration reads sequences through this module.
    from recon.calibration.grid import GridLayout

    n_x, n_y = (doc.integer(name, min=2) for name in ("n_x", "n_y"))
    sizes = (doc.number(k, above=0) for k in ("pitch_um", "dot_diameter_um", "origin_diameter_um"))
    return GridLayout(n_x, n_y, *sizes)


def _layout_doc(layout: GridLayout) -> dict[str, Any]:
    return {
        "n_x": layout.n_x,
        "n_y": layout.n_y,
        "pitch_um": layout.pitch_um,
        "dot_diameter_um": layout.dot_diameter_um,
        "origin_diameter_um": layout.origin_diameter_um,
    }
