"""Cameras behind one interface: ``grab()`` returns an 8-bit greyscale frame.

A vendor camera plugs in behind the same interface (docs/rig.md: GenICam through
``harvesters``, or the vendor's Python SDK); the file-sequence camera replays recorded frames.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Protocol

import cv2
import numpy as np

from rig.errors import RigError


class CameraError(RigError):
    """A frame that cannot be grabbed (missing, unreadable, sequence exhausted)."""


class Camera(Protocol):
    """What the rig needs of a camera."""

    exposure_ms: float

    def grab(self) -> np.ndarray:
        """Return the next frame, (H, W) uint8."""
        ...


class FileSequenceCamera:
    """Replay image files (PNG or TIFF, 8-bit greyscale) in order, one per ``grab``.

    Parameters
    ----------
    paths
        The frames, in order.
    exposure_ms
        Reported exposure time, ms (recorded with the frames; not applied to them).
    loop
        Start again after the last frame instead of raising ``CameraError``.
    """

    def __init__(
        self, paths: Sequence[str | Path], *, exposure_ms: float = 100.0, loop: bool = False
    ) -> None:
        if not paths:
            raise CameraError("a file-sequence camera needs at least one file")
        self.paths = [Path(p) for p in paths]
        self.exposure_ms = exposure_ms
        self.loop = loop
        self.index = 0

    def grab(self) -> np.ndarray:
        """Read the next file as an (H, W) uint8 frame."""
        if self.index >= len(self.paths):
            if not self.loop:
                raise CameraError(f"sequence exhausted after {len(self.paths)} frames")
            self.index = 0
        path = self.paths[self.index]
        frame = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if frame is None:
            raise CameraError(f"{path}: missing or not a readable image")
        if frame.ndim != 2 or frame.dtype != np.uint8:
            raise CameraError(f"{path}: expected 8-bit greyscale, got {frame.dtype} {frame.shape}")
        self.index += 1
        return frame
