"""The calibration file ``calib.json`` (``fiberbond-calib/1``): camera matrices per frame."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from recon.camera import pixel_size_um
from recon.errors import FormatError
from recon.io.jsonfile import as_array, as_number, check_format, load_json, require, write_json

FORMAT = "fiberbond-calib"
MAJOR = 1
CAMERAS = ("C1", "C2")
FRAMES = ("N", "S", "W")


@dataclass(frozen=True)
class StageAxis:
    """The rotary stage's axis in ``frame``; ``point_um`` is where it meets the sample plane."""

    frame: str
    point_um: np.ndarray  # (3,) µm
    direction: np.ndarray  # (3,) unit vector, counter-clockwise positive seen from above


@dataclass(frozen=True)
class Calibration:
    """Camera matrices of C1 and C2 in each manipulator frame, and what goes with them."""

    image_size: tuple[int, int]  # (width, height) px
    P: dict[str, dict[str, np.ndarray]]  # camera -> frame -> (3, 4)
    t_c_px: np.ndarray  # (2,) C1 -> C2 pixel translation on the sample plane
    reprojection_rms_px: dict[str, dict[str, float]] = field(default_factory=dict)
    stage: StageAxis | None = None
    tool_offsets_um: dict[str, np.ndarray] = field(default_factory=dict)  # frame -> (3,)
    zoom: float | None = None
    extra: dict[str, Any] = field(default_factory=dict)  # unknown keys, kept on rewrite
    source: Path | None = None

    @property
    def frames(self) -> tuple[str, ...]:
        """Frames that both cameras have matrices for, in N, S, W order."""
        return tuple(f for f in FRAMES if all(f in self.P[c] for c in CAMERAS))

    def camera_pair(self, frame: str) -> tuple[np.ndarray, np.ndarray]:
        """Return (P1, P2), the C1 and C2 matrices of ``frame``; error if the frame is missing."""
        if frame not in self.frames:
            have = ", ".join(self.frames) or "none"
            raise FormatError(
                self.source,
                f"this calibration has no camera matrices for frame {frame!r} (has: {have})",
                key="cameras",
            )
        return self.P["C1"][frame], self.P["C2"][frame]

    def tool_offset_um(self, frame: str) -> np.ndarray:
        """Vector from the dot-grid origin to the closed-jaw centre in ``frame`` (zero if unset)."""
        return self.tool_offsets_um.get(frame, np.zeros(3))

    def pixel_size_um(self, camera: str = "C1") -> float:
        """µm per pixel of ``camera`` on the sample plane, where the stage axis meets it.

        The size is the same in every frame (they differ by rigid motions). Without a stage
        axis it is taken at the origin of the first frame, which may lie mm from the field: at
        a working distance of about 100 mm that can be off by a few per cent.
        """
        if self.stage is not None and self.stage.frame in self.P[camera]:
            return pixel_size_um(self.P[camera][self.stage.frame], self.stage.point_um)
        return pixel_size_um(next(iter(self.P[camera].values())), np.zeros(3))


def read_calib(path: str | Path) -> Calibration:
    """Read and validate ``calib.json``; raise `FormatError` naming the key on any fault."""
    path = Path(path)
    doc = load_json(path)
    check_format(doc, FORMAT, MAJOR, path)
    size = as_array(require(doc, "image_size", path), (2,), path, "image_size")
    if np.any(size < 1) or np.any(size != np.round(size)):
        raise FormatError(path, "expected two positive whole numbers", key="image_size")
    cameras = require(doc, "cameras", path)
    P: dict[str, dict[str, np.ndarray]] = {}
    for cam in CAMERAS:
        entry = require(cameras, cam, path, prefix="cameras.")
        mats = require(entry, "P", path, prefix=f"cameras.{cam}.")
        if not isinstance(mats, dict) or not mats:
            raise FormatError(path, "expected an object of frames", key=f"cameras.{cam}.P")
        P[cam] = {}
        for frame, value in mats.items():
            key = f"cameras.{cam}.P.{frame}"
            if frame not in FRAMES:
                raise FormatError(path, f"unknown frame; expected one of {FRAMES}", key=key)
            matrix = as_array(value, (3, 4), path, key)
            if np.linalg.matrix_rank(matrix) < 3:
                raise FormatError(path, "camera matrix is singular (rank < 3)", key=key)
            P[cam][frame] = matrix
    t_c = as_array(require(doc, "t_c", path), (2,), path, "t_c")
    rms: dict[str, dict[str, float]] = {}
    for cam, per_frame in (doc.get("reprojection_rms_px") or {}).items():
        if not isinstance(per_frame, dict):
            raise FormatError(path, "expected an object", key=f"reprojection_rms_px.{cam}")
        rms[cam] = {
            f: as_number(v, path, f"reprojection_rms_px.{cam}.{f}") for f, v in per_frame.items()
        }
    stage = None
    if doc.get("stage") is not None:
        raw = doc["stage"]
        frame = require(raw, "frame", path, prefix="stage.")
        if frame not in FRAMES:
            raise FormatError(path, f"expected one of {FRAMES}", key="stage.frame")
        direction = as_array(
            require(raw, "axis_dir", path, prefix="stage."), (3,), path, "stage.axis_dir"
        )
        norm = np.linalg.norm(direction)
        if norm == 0:
            raise FormatError(path, "axis direction is the zero vector", key="stage.axis_dir")
        point = as_array(
            require(raw, "axis_point", path, prefix="stage."), (3,), path, "stage.axis_point"
        )
        stage = StageAxis(frame=frame, point_um=point, direction=direction / norm)
    offsets, zoom = read_tool_offsets_and_zoom(doc, path)
    known = {
        "format",
        "image_size",
        "cameras",
        "t_c",
        "reprojection_rms_px",
        "stage",
        "tool_offsets",
        "zoom",
    }
    return Calibration(
        image_size=(int(size[0]), int(size[1])),
        P=P,
        t_c_px=t_c,
        reprojection_rms_px=rms,
        stage=stage,
        tool_offsets_um=offsets,
        zoom=zoom,
        extra={k: v for k, v in doc.items() if k not in known},
        source=path,
    )


def read_tool_offsets_and_zoom(
    doc: dict[str, Any], path: Path
) -> tuple[dict[str, np.ndarray], float | None]:
    """Read the optional ``tool_offsets`` (frame -> (3,) µm) and ``zoom`` keys of ``doc``."""
    offsets = {}
    for frame, value in (doc.get("tool_offsets") or {}).items():
        if frame not in FRAMES:
            raise FormatError(
                path, f"unknown frame; expected one of {FRAMES}", key=f"tool_offsets.{frame}"
            )
        offsets[frame] = as_array(value, (3,), path, f"tool_offsets.{frame}")
    zoom = None if doc.get("zoom") is None else as_number(doc["zoom"], path, "zoom")
    return offsets, zoom


def write_calib(path: str | Path, calib: Calibration) -> Path:
    """Write ``calib`` as ``calib.json`` (``fiberbond-calib/1``)."""
    doc: dict[str, Any] = {
        **calib.extra,
        "format": f"{FORMAT}/{MAJOR}",
        "image_size": list(calib.image_size),
        "cameras": {c: {"P": {f: m for f, m in calib.P[c].items()}} for c in CAMERAS},
        "t_c": calib.t_c_px,
    }
    if calib.reprojection_rms_px:
        doc["reprojection_rms_px"] = calib.reprojection_rms_px
    if calib.stage is not None:
        doc["stage"] = {
            "frame": calib.stage.frame,
            "axis_point": calib.stage.point_um,
            "axis_dir": calib.stage.direction,
        }
    if calib.tool_offsets_um:
        doc["tool_offsets"] = calib.tool_offsets_um
    if calib.zoom is not None:
        doc["zoom"] = calib.zoom
    return write_json(path, doc)
