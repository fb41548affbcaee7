"""Atomic writes of the review's RGB images (every workbench file is replaced, never torn)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from recon.errors import ImageError
from recon.io.atomic import write_bytes_atomically


def write_rgb_png(path: str | Path, image_rgb: np.ndarray) -> Path:
    """Write an (H, W, 3) uint8 RGB image as PNG atomically."""
    path = Path(path)
    image = np.asarray(image_rgb)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f"expected an (H, W, 3) uint8 image, got {image.dtype} {image.shape}")
    ok, buffer = cv2.imencode(".png", np.ascontiguousarray(image[:, :, ::-1]))
    if not ok:
        raise ImageError(path, "PNG encoding failed")
    return write_bytes_atomically(path, buffer.tobytes())
