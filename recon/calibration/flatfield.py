"""Flat-field correction of calibration images from a camera's dark and flat frames."""

from __future__ import annotations

import numpy as np

from recon.errors import ImageError


def correct_flat_field(image: np.ndarray, dark: np.ndarray, flat: np.ndarray) -> np.ndarray:
    """Return ``(image - dark) / (flat - dark) * mean(flat - dark)`` as float32 (FORMATS.md).

    The correction divides out the illumination's and the optics' gain (vignetting) and
    removes the dark level, keeping the image's grey-level scale. Pixels where the flat is not
    above the dark (dead pixels) keep ``image - dark``.

    Parameters
    ----------
    image, dark, flat : (H, W) greyscale images of one camera, of one size.
    """
    if not image.shape == dark.shape == flat.shape:
        raise ImageError(
            None,
            f"flat-field frames of {dark.shape} and {flat.shape} px do not fit an image of "
            f"{image.shape} px",
        )
    d = dark.astype(np.float32)
    gain = flat.astype(np.float32) - d
    live = gain > 0
    if not live.any():
        raise ImageError(None, "the flat frame is nowhere brighter than the dark frame")
    mean = np.float32(gain[live].mean())
    signal = image.astype(np.float32) - d
    return np.where(live, signal * mean / np.where(live, gain, 1), signal).astype(np.float32)
