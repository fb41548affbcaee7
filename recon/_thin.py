"""Compiled Zhang-Suen thinning that gives scikit-image's skeleton, visiting only border pixels.

The algorithm is the parallel two-sub-iteration thinning of Zhang and Suen (1984) as
scikit-image implements it (`skimage.morphology.skeletonize`, 2-D path): in each sub-iteration
every foreground pixel is judged on the image as it was when the sub-iteration began, by a
table of its 8-neighbour pattern that says whether it may go in the first sub-iteration, the
second, both or neither; the judged pixels are removed together, and the two sub-iterations
repeat until a round removes nothing. scikit-image's table is not the 1984 paper's rules: it
departs from them in 25 of the 256 patterns (`_DEPARTURES`), most visibly by deleting the
corner pixel of a 4-connected staircase, which the paper's rules keep. To give the same
skeleton pixel for pixel, `removal_table` builds the paper's rules and applies those
departures (the departures are facts about scikit-image's table, BSD-3-Clause, measured on
scikit-image 0.26; the test compares whole skeletons with `skeletonize`).

scikit-image scans the whole box in every sub-iteration. Only a pixel with a background
neighbour can be removed, and a pixel's verdict changes only when a neighbour goes, so here a
list of candidates is kept: the pixels with a background neighbour at first, then in each
sub-iteration the candidates the table may still remove in a later one plus the foreground
neighbours of the pixels just removed. The work is the mask's area once plus its shrinking
border per sub-iteration, instead of the box's area per sub-iteration.
Numba caches the compiled code in ``NUMBA_CACHE_DIR``.
"""

from __future__ import annotations

import numba
import numpy as np

# Bit k of a pattern code is the k-th 8-neighbour clockwise from the top left (the order of
# scikit-image's codes): 0 NW, 1 N, 2 NE, 3 E, 4 SE, 5 S, 6 SW, 7 W.
FIRST, SECOND = 1, 2  # table bits: removable in the first / the second sub-iteration

# Where scikit-image's table departs from the paper's rules: pattern code -> its value
# (0 keep, FIRST, SECOND, FIRST | SECOND). Grouped by the neighbours that are on.
_NW, _N, _NE, _E, _SE, _S, _SW, _W = (1 << k for k in range(8))
_BOTH = FIRST | SECOND
_DEPARTURES = {
    # Two 4-neighbours at a right angle (a staircase corner): removed in both (paper: kept).
    _N | _E: _BOTH,
    _E | _S: _BOTH,
    _S | _W: _BOTH,
    _W | _N: _BOTH,
    # Two adjacent neighbours (paper: removed in both).
    _NW | _N: FIRST,
    _N | _NE: FIRST,
    _NE | _E: FIRST,
    _E | _SE: SECOND,
    _SE | _S: 0,
    _S | _SW: SECOND,
    _SW | _W: SECOND,
    _W | _NW: 0,
    # Three neighbours along a corner of the ring (paper: removed in both).
    _N | _NE | _E: FIRST,
    _E | _SE | _S: SECOND,
    _S | _SW | _W: SECOND,
    _W | _NW | _N: FIRST,
    # A staircase corner with one more diagonal neighbour (paper: kept).
    _NW | _N | _E: FIRST,
    _N | _E | _SE: SECOND,
    _E | _S | _SW: SECOND,
    _S | _SE | _W: SECOND,
    _NW | _S | _W: FIRST,
    _N | _SW | _W: FIRST,
    _N | _NE | _W: FIRST,
    # Four neighbours (paper: kept).
    _NE | _E | _S | _SW: SECOND,
    _N | _NE | _SW | _W: FIRST,
}


def removal_table() -> np.ndarray:
    """Return the (256,) uint8 verdict of every 8-neighbour pattern (bits FIRST and SECOND).

    The paper's rules, with P2..P9 the neighbours clockwise from N: the pixel has 2 to 6
    neighbours on, exactly one off-to-on transition around P2..P9, and in the first
    sub-iteration P2 P4 P6 = P4 P6 P8 = 0, in the second P2 P4 P8 = P2 P6 P8 = 0; then
    scikit-image's departures.
    """
    table = np.zeros(256, np.uint8)
    for code in range(256):
        nw, n, ne, e, se, s, sw, w = ((code >> k) & 1 for k in range(8))
        ring = (n, ne, e, se, s, sw, w, nw)  # P2 .. P9
        transitions = sum(ring[i] == 0 and ring[(i + 1) % 8] == 1 for i in range(8))
        if not (2 <= sum(ring) <= 6 and transitions == 1):
            continue
        if n * e * s == 0 and e * s * w == 0:
            table[code] |= FIRST
        if n * e * w == 0 and n * s * w == 0:
            table[code] |= SECOND
    for code, value in _DEPARTURES.items():
        table[code] = value
    return table


@numba.njit(cache=True, nogil=True)
def _code(flat: np.ndarray, i: int, offsets: np.ndarray) -> int:  # pragma: no cover - compiled
    code = 0
    for k in range(8):
        if flat[i + offsets[k]]:
            code |= 1 << k
    return code


@numba.njit(cache=True, nogil=True)
def thin_in_place(buffer: np.ndarray, width: int, table: np.ndarray) -> None:  # pragma: no cover
    """Thin an image held row-major in ``buffer``, its border rows and columns 0.

    Parameters
    ----------
    buffer : (K,) uint8, K a multiple of 8: the (H, W) image, 1 on the foreground, in its first
        H * W bytes (0 after them); thinned in place.
    width : W.
    table : (256,) uint8 from `removal_table`.
    """
    w = width
    flat = buffer
    offsets = np.array([-w - 1, -w, -w + 1, 1, w + 1, w, w - 1, -1], np.int64)
    # Foreground pixels, found a word of 8 pixels at a time (most of the box is background).
    words = buffer.view(np.uint64)
    n_on = 0
    for k in range(words.shape[0]):
        if words[k]:
            for i in range(8 * k, 8 * k + 8):
                n_on += flat[i] != 0
    current = np.empty(n_on, np.int64)
    following = np.empty(n_on, np.int64)
    removed = np.empty(n_on, np.int64)
    listed = np.zeros(flat.shape[0], np.uint8)
    n = 0
    for k in range(words.shape[0]):
        if words[k]:
            for i in range(8 * k, 8 * k + 8):
                if flat[i]:
                    current[n] = i
                    listed[i] = 1
                    n += 1
    while True:
        removed_any = False
        for step in (FIRST, SECOND):
            n_next = 0
            n_removed = 0
            for k in range(n):
                i = current[k]
                verdict = table[_code(flat, i, offsets)]
                if verdict & step:
                    removed[n_removed] = i
                    n_removed += 1
                elif verdict:
                    following[n_next] = i
                    n_next += 1
                else:
                    listed[i] = 0
            for k in range(n_removed):
                flat[removed[k]] = 0
                listed[removed[k]] = 0
            for k in range(n_removed):
                for o in range(8):
                    j = removed[k] + offsets[o]
                    if flat[j] and not listed[j]:
                        listed[j] = 1
                        following[n_next] = j
                        n_next += 1
            current, following = following, current
            n = n_next
            removed_any = removed_any or n_removed > 0
        if not removed_any:
            return
