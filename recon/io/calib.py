"""The calibration file ``calib.json`` (``fiberbond-calib/1``): camera matrices per frame."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from recon.camera import pixel_size_um
from recon.errors import FormatError
from recon.io.jsonfile import Doc, write_json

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


#: Largest image side accepted, px: far beyond any camera sensor.
MAX_IMAGE_SIDE_PX = 65535
#: Largest coordinate or offset accepted, µm (1 m, beyond any microscope rig's travel).
MAX_LENGTH_UM = 1e6
#: Largest camera-matrix entry accepted; files hold P at pixel scale (entries near 1e9).
MAX_MATRIX_ENTRY = 1e15
#: Largest magnification accepted (a stereo microscope's zoom optics give well under 100x).
MAX_ZOOM = 100.0
_KNOWN = {
    "format", "image_size", "cameras", "t_c", "reprojection_rms_px", "stage", "tool_offsets",
    "zoom",
}  # fmt: skip


def read_calib(path: str | Path) -> Calibration:
    """Read and validate ``calib.json``; raise `FormatError` naming the key on any fault.

    Every field has a type and a range (docs/formats.md): booleans are not numbers, ``t_c``
    is smaller than the image (the sample plane must be seen by both cameras), lengths are
    below `MAX_LENGTH_UM`, ``zoom`` is in (0, `MAX_ZOOM`].
    """
    doc = Doc.load(path, FORMAT, MAJOR)
    width, height = read_image_size(doc)
    cameras = doc.sub("cameras")
    P: dict[str, dict[str, np.ndarray]] = {}
    for cam in CAMERAS:
        mats = cameras.sub(cam).sub("P")
        if not mats.value:
            raise mats.error("expected an object of frames")
        P[cam] = {}
        for frame in mats.names(FRAMES, what="frame"):
            matrix = mats.array(frame, (3, 4), max_abs=MAX_MATRIX_ENTRY)
            if np.linalg.matrix_rank(matrix) < 3:
                raise mats.error("camera matrix is singular (rank < 3)", frame)
            P[cam][frame] = matrix
    t_c = doc.array("t_c", (2,))
    if abs(t_c[0]) >= width or abs(t_c[1]) >= height:
        raise doc.error(
            f"expected a shift smaller than the image ({width}x{height} px), got {t_c.tolist()}",
            "t_c",
        )
    rms: dict[str, dict[str, float]] = {}
    if doc.has("reprojection_rms_px"):
        per_camera = doc.sub("reprojection_rms_px")
        for cam in per_camera.names(CAMERAS, what="camera"):
            per_frame = per_camera.sub(cam)
            rms[cam] = {
                f: per_frame.number(f, min=0, max=max(width, height))
                for f in per_frame.names(FRAMES, what="frame")
            }
    stage = None
    if doc.has("stage"):
        raw = doc.sub("stage")
        direction = raw.array("axis_dir", (3,), max_abs=MAX_LENGTH_UM)
        norm = np.linalg.norm(direction)
        if norm == 0:
            raise raw.error("axis direction is the zero vector", "axis_dir")
        stage = StageAxis(
            frame=raw.str("frame", choices=FRAMES),
            point_um=raw.array("axis_point", (3,), max_abs=MAX_LENGTH_UM),
            direction=direction / norm,
        )
    offsets, zoom = read_tool_offsets_and_zoom(doc)
    return Calibration(
        image_size=(width, height),
        P=P,
        t_c_px=t_c,
        reprojection_rms_px=rms,
        stage=stage,
        tool_offsets_um=offsets,
        zoom=zoom,
        extra=doc.extra(_KNOWN),
        source=doc.path,
    )


def read_image_size(doc: Doc) -> tuple[int, int]:
    """Read ``image_size``, ``[width, height]`` in whole pixels (1 to `MAX_IMAGE_SIDE_PX`)."""
    size = doc.array("image_size", (2,))
    if np.any(size < 1) or np.any(size > MAX_IMAGE_SIDE_PX) or np.any(size != np.round(size)):
        raise doc.error(
            f"expected two whole numbers from 1 to {MAX_IMAGE_SIDE_PX}, got {size.tolist()}",
            "image_size",
        )
    return int(size[0]), int(size[1])


def read_tool_offsets_and_zoom(doc: Doc) -> tuple[dict[str, np.ndarray], float | None]:
    """Read the optional ``tool_offsets`` (frame -> (3,) µm) and ``zoom`` keys of ``doc``."""
    offsets = {}
    if doc.has("tool_offsets"):
        raw = doc.sub("tool_offsets")
        offsets = {
            f: raw.array(f, (3,), max_abs=MAX_LENGTH_UM) for f in raw.names(FRAMES, what="frame")
        }
    zoom = doc.number("zoom", above=0, max=MAX_ZOOM) if doc.has("zoom") else None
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
