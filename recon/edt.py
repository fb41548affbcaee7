"""The exact Euclidean distance transform, the same in every process and on every machine.

OpenCV's precise distance transform (``cv2.DIST_MASK_PRECISE``) splits its passes over its
thread pool, and its float32 result differs in the last bits with the number of threads (up to
4e-6 px measured here): a detection in a worker held to one OpenCV thread
(`recon.parallel.ONE_THREAD_ENV`) would differ from the same detection in a process with one
thread per core, and a width at a rule's edge could decide legality differently. It therefore
always runs on one OpenCV thread.
"""

from __future__ import annotations

import threading

import cv2
import numpy as np

_ONE_AT_A_TIME = threading.Lock()  # the thread count is OpenCV's global setting


def distance_to_background_px(mask_u8: np.ndarray) -> np.ndarray:
    """Each pixel's distance to the nearest zero pixel's centre, (H, W) float32 px."""
    with _ONE_AT_A_TIME:
        threads = cv2.getNumThreads()
        cv2.setNumThreads(1)
        try:
            return cv2.distanceTransform(mask_u8, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        finally:
            cv2.setNumThreads(threads)
