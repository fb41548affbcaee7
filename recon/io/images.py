"""Read and write the camera images: 8-bit greyscale PNG or TIFF, fibres bright on dark."""

from __future__ import annotations

import io
import warnings
from pathlib import Path

import cv2
import numpy as np
from PIL import Image, UnidentifiedImageError

from recon.errors import ImageError
from recon.io.atomic import write_bytes_atomically

_FORMATS = {"PNG", "TIFF"}


def read_image(path: str | Path, *, size: tuple[int, int] | None = None) -> np.ndarray:
    """Read an 8-bit greyscale PNG or TIFF.

    Parameters
    ----------
    path : the image file.
    size : expected ``(width, height)`` in pixels (the calibration's ``image_size``), or None.

    Returns
    -------
    (H, W) uint8 image.

    Raises
    ------
    ImageError
        The file is missing, not a PNG/TIFF, unreadable or truncated, not 8-bit greyscale, or
        not of ``size``.
    """
    path = Path(path)
    if not path.is_file():
        raise ImageError(path, "image file does not exist")
    want = "" if size is None else f" (expected {size[0]}x{size[1]} px)"
    try:
        data = path.read_bytes()
        # Pillow reads the header only (format, mode, size, its bomb limits) and reports some
        # corrupt headers only by a warning: treat it as the fault it is.
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            with Image.open(io.BytesIO(data)) as im:
                if im.format not in _FORMATS:
                    raise ImageError(path, f"expected a PNG or TIFF image, got {im.format}")
                if im.mode != "L":
                    raise ImageError(
                        path, f"expected 8-bit greyscale (mode 'L'), got mode {im.mode!r}"
                    )
                # The header gives the size: refuse a wrong one before decoding any pixel.
                if size is not None and im.size != tuple(size):
                    raise ImageError(
                        path,
                        f"expected {size[0]}x{size[1]} px (width x height), "
                        f"got {im.size[0]}x{im.size[1]}",
                    )
                shape = (im.size[1], im.size[0])
    except (Image.DecompressionBombError, Image.DecompressionBombWarning) as exc:
        raise ImageError(path, f"too large to decode safely: {exc}{want}") from None
    except UnidentifiedImageError:
        raise ImageError(path, "not a readable PNG or TIFF image") from None
    except (OSError, SyntaxError, ValueError, Warning) as exc:
        raise ImageError(path, f"unreadable or truncated image: {exc}") from None
    # OpenCV decodes the pixels (12 % less CPU than Pillow, the decode floor's own reader) and
    # returns None on a truncated stream or a failed checksum.
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if image is None or image.shape != shape or image.dtype != np.uint8:
        raise ImageError(path, f"unreadable or truncated image: the pixel data do not decode{want}")
    return image


def write_png(
    path: str | Path, image: np.ndarray, *, compression: int = 3, rle: bool = False
) -> Path:
    """Write a (H, W) uint8 image as PNG atomically; the same array gives the same bytes.

    ``compression`` is zlib's level (0-9); ``rle`` selects run-length deflate, smaller and
    faster for dark frames with sparse noise (calibration images).
    """
    path = Path(path)
    image = np.asarray(image)
    if image.ndim != 2 or image.dtype != np.uint8:
        raise ValueError(f"expected a (H, W) uint8 image, got {image.dtype} {image.shape}")
    params = [cv2.IMWRITE_PNG_COMPRESSION, compression]
    if rle:
        params += [cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_RLE]
    ok, buffer = cv2.imencode(".png", image, params)
    if not ok:
        raise ImageError(path, "PNG encoding failed")
    return write_bytes_atomically(path, buffer.tobytes())
