"""Compiled area binning of an 8-bit image by 4 or 8, equal to OpenCV's ``INTER_AREA``.

OpenCV's whole-factor area resize sums every block and rounds ``sum / factor²`` to the nearest
integer, halves to even; for factors other than 2 it does so one pixel at a time (3 ms for a
5 Mpx frame by 4). Here each row is read four pixels at a time as one 32-bit word whose bytes
are summed in two steps (SWAR), and the block sums are rounded the same way in integers
(``factor²`` is a power of two): 0.4 ms. `recon.background` bins with it;
tests/recon/test_background.py checks it against `cv2.resize`.
"""

from __future__ import annotations

import numba
import numpy as np

FACTORS = (4, 8)
"""The binning factors of the compiled path (a whole number of 32-bit words, factor² a power
of two); any other goes to `cv2.resize`."""


@numba.njit(cache=True, nogil=True)
def area_bin_u8(image: np.ndarray, factor: int) -> np.ndarray:  # pragma: no cover - compiled
    """Mean of every ``factor`` x ``factor`` block of a C-contiguous uint8 image, rounded.

    Parameters
    ----------
    image : (H, W) uint8, C-contiguous.
    factor : 4 or 8.

    Returns
    -------
    (H // factor, W // factor) uint8; the rows and columns beyond the last whole block are
    left out.
    """
    h, w = image.shape
    hb, wb = h // factor, w // factor
    words = factor // 4
    shift = 4 if factor == 4 else 6
    half = 1 << (shift - 1)
    low = (1 << shift) - 1
    out = np.empty((hb, wb), np.uint8)
    acc = np.empty(wb, np.uint32)
    for br in range(hb):
        acc[:] = 0
        for r in range(factor * br, factor * br + factor):
            row = image[r, : factor * wb].view(np.uint32)
            for bc in range(wb):
                s = np.uint32(0)
                for k in range(words * bc, words * bc + words):
                    x = row[k]
                    y = (x & 0x00FF00FF) + ((x >> 8) & 0x00FF00FF)
                    s += (y & 0xFFFF) + (y >> 16)
                acc[bc] += s
        for bc in range(wb):
            s = acc[bc]
            q = s >> shift
            rem = s & low
            up = rem > half or (rem == half and (q & 1) == 1)
            out[br, bc] = q + 1 if up else q
    return out
