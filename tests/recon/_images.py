"""Hand-made bond images and skeletons for the preprocessing, skeleton and sorting tests.

The drawn bonds live in `workbench.synth.drawn` (the benchmark draws them too).
"""

from __future__ import annotations

import cv2
import numpy as np
from skimage.morphology import skeletonize

from workbench.synth.drawn import (
    CASES,
    FULL_PIXEL_UM,
    FULL_SHAPE,
    BondImage,
    curve,
    make_case,
    render,
)

__all__ = [
    "CASES",
    "FULL_PIXEL_UM",
    "FULL_SHAPE",
    "BondImage",
    "curve",
    "make_case",
    "render",
    "skeleton_from_polylines",
]


def skeleton_from_polylines(polylines: list[np.ndarray], shape: tuple[int, int]) -> np.ndarray:
    """Rasterise polylines of [u, v] vertices one pixel wide (8-connected), (H, W) bool.

    Joined short segments can leave doubled pixels on curves; a Zhang-Suen pass removes them
    and leaves one-pixel lines as they are.
    """
    canvas = np.zeros(shape, np.uint8)
    for line in polylines:
        pts = np.round(np.asarray(line, float)).astype(np.int32)
        cv2.polylines(canvas, [pts], False, 1, 1, cv2.LINE_8)
    return skeletonize(canvas.astype(bool))
