"""Flat-field correction from a camera's dark and flat frames (``flat_field`` in dataset.json).

A dark frame (no light, same exposure) holds the sensor's offset and hot pixels; a flat frame
(an empty, evenly lit field through the same optics) holds the offset plus the light the optics
deliver to every pixel: vignetting, uneven illumination, dust on the sensor. The corrected image
is ``(image - dark) / (flat - dark) * mean(flat - dark)`` (FORMATS.md): offset removed, every
pixel brought to the mean gain, levels kept in DN of the original scale.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from recon.errors import ImageError
from recon.io.images import read_image

SATURATED_DN = 255  # an 8-bit flat pixel at this level measured no gain


@dataclass(frozen=True)
class FlatField:
    """One camera's correction, ready to apply: the dark level and the per-pixel gain."""

    dark_dn: np.ndarray  # (H, W) float32, the dark frame
    gain: np.ndarray  # (H, W) float32, mean(flat - dark) / (flat - dark)

    def correct(self, image_u8: np.ndarray, *, path: str | Path | None = None) -> np.ndarray:
        """Return the corrected (H, W) uint8 image, rounded and clipped to 0-255.

        Raises
        ------
        ImageError
            The image (named by ``path``) is not of the frames' size.
        """
        if image_u8.shape != self.dark_dn.shape:
            raise ImageError(
                path,
                f"expected {self.dark_dn.shape[1]}x{self.dark_dn.shape[0]} px like its camera's "
                f"flat-field frames, got {image_u8.shape[1]}x{image_u8.shape[0]}",
            )
        out = cv2.subtract(image_u8.astype(np.float32), self.dark_dn)
        cv2.multiply(out, self.gain, dst=out)
        return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def flat_field_from_frames(
    dark_u8: np.ndarray,
    flat_u8: np.ndarray,
    *,
    dark_path: str | Path | None = None,
    flat_path: str | Path | None = None,
) -> FlatField:
    """Check a dark and a flat frame and build the correction.

    Raises
    ------
    ImageError
        The frames differ in size; the flat is saturated somewhere (its gain there is unknown);
        or the flat is not brighter than the dark everywhere (zero or negative gain).
    """
    if dark_u8.shape != flat_u8.shape:
        raise ImageError(
            dark_path,
            f"dark frame is {dark_u8.shape[1]}x{dark_u8.shape[0]} px, its flat frame "
            f"{flat_path} is {flat_u8.shape[1]}x{flat_u8.shape[0]}",
        )
    saturated = np.argwhere(flat_u8 >= SATURATED_DN)
    if saturated.size:
        r, c = saturated[0]
        raise ImageError(
            flat_path,
            f"flat frame saturated at {len(saturated)} pixels (first at column {c}, row {r}): "
            "expose the flat below 255 DN",
        )
    signal = flat_u8.astype(np.float32) - dark_u8.astype(np.float32)
    dead = np.argwhere(signal <= 0)
    if dead.size:
        r, c = dead[0]
        raise ImageError(
            flat_path,
            f"flat frame not brighter than its dark frame at {len(dead)} pixels (first at "
            f"column {c}, row {r}): the gain there is zero or negative",
        )
    gain = (np.float32(signal.mean()) / signal).astype(np.float32)
    return FlatField(dark_dn=dark_u8.astype(np.float32), gain=gain)


def read_flat_field(
    dark: str | Path, flat: str | Path, *, size: tuple[int, int] | None = None
) -> FlatField:
    """Read a camera's dark and flat frames (8-bit PNG or TIFF) and build the correction.

    ``size`` is the expected ``(width, height)`` (the calibration's ``image_size``).
    """
    return flat_field_from_frames(
        read_image(dark, size=size), read_image(flat, size=size), dark_path=dark, flat_path=flat
    )
