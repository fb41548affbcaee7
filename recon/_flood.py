"""Compiled flooding kernel: object counts of a masked image at every grey level in one pass.

Pixels are added in decreasing grey level and joined to their added 8-neighbours with a
union-find (union by size, path halving). Each root keeps its component's bounding box, so the
"diameter" (the larger side of the bounding box) of a merged component is known at once and
the number of components whose diameter reaches a size is updated on every union. The kernels
take the pixels to visit as a list (`cv2.findNonZero` order), not a mask to scan: a bond is a
few per cent of a frame. `low_object` labels the image at T the same way; `fill_small_holes`
fills a mask's small holes for `recon.preprocess.clean_mask`.
Numba caches the compiled code in ``NUMBA_CACHE_DIR`` (the test script sets ``.numba_cache``).
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def _find(parent: np.ndarray, i: int) -> int:
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


@numba.njit(cache=True, nogil=True)
def _union(
    parent: np.ndarray,
    size: np.ndarray,
    rmin: np.ndarray,
    rmax: np.ndarray,
    cmin: np.ndarray,
    cmax: np.ndarray,
    ra: int,
    rb: int,
) -> int:
    """Join the components of roots ``ra`` and ``rb`` (union by size); return the new root,
    which keeps the bounding box of both."""
    if size[ra] < size[rb]:
        ra, rb = rb, ra
    parent[rb] = ra
    size[ra] += size[rb]
    rmin[ra] = min(rmin[ra], rmin[rb])
    rmax[ra] = max(rmax[ra], rmax[rb])
    cmin[ra] = min(cmin[ra], cmin[rb])
    cmax[ra] = max(cmax[ra], cmax[rb])
    return ra


@numba.njit(cache=True, nogil=True)
def flood_counts(
    image: np.ndarray, points: np.ndarray, low_dn: int, size_a_px: int, size_b_px: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    """Count the 8-connected components of ``{image >= t} & mask`` for every level ``t``.

    Parameters
    ----------
    image : (H, W) uint8.
    points : (N, 2) int32 (column, row) of the pixels of the mask, every one ``>= low_dn``
        (`cv2.findNonZero` of the mask): the pixels that may be foreground.
    low_dn : lowest level to flood down to.
    size_a_px, size_b_px : two diameters (larger bounding-box side, px).

    Returns
    -------
    counts_all, counts_a, counts_b : (256,) int64; components at each level ``t >= low_dn``,
    all of them and those whose diameter reaches ``size_a_px`` and ``size_b_px``.
    """
    h, w = image.shape
    n = points.shape[0]
    hist = np.zeros(257, np.int64)
    for k in range(n):
        hist[image[points[k, 1], points[k, 0]]] += 1
    # Bucket start of each level when levels are laid out from 255 down.
    start = np.zeros(257, np.int64)
    for level in range(254, -1, -1):
        start[level] = start[level + 1] + hist[level + 1]
    fill = start.copy()
    order = np.empty(n, np.int64)
    index = np.full(h * w, -1, np.int32)
    for k in range(n):
        level = image[points[k, 1], points[k, 0]]
        order[fill[level]] = points[k, 1] * w + points[k, 0]
        fill[level] += 1
    parent = np.empty(n, np.int64)
    size = np.empty(n, np.int64)
    rmin = np.empty(n, np.int64)
    rmax = np.empty(n, np.int64)
    cmin = np.empty(n, np.int64)
    cmax = np.empty(n, np.int64)
    counts_all = np.zeros(256, np.int64)
    counts_a = np.zeros(256, np.int64)
    counts_b = np.zeros(256, np.int64)
    n_all = 0
    n_a = 0
    n_b = 0
    for level in range(255, low_dn - 1, -1):
        for k in range(start[level], start[level] + hist[level]):
            flat = order[k]
            r = flat // w
            c = flat - r * w
            index[flat] = k
            parent[k] = k
            size[k] = 1
            rmin[k] = r
            rmax[k] = r
            cmin[k] = c
            cmax[k] = c
            n_all += 1
            if size_a_px <= 1:
                n_a += 1
            if size_b_px <= 1:
                n_b += 1
            for dr in range(-1, 2):
                rr = r + dr
                if rr < 0 or rr >= h:
                    continue
                for dc in range(-1, 2):
                    cc = c + dc
                    if (dr == 0 and dc == 0) or cc < 0 or cc >= w:
                        continue
                    q = int(index[rr * w + cc])
                    if q < 0:
                        continue
                    ra = _find(parent, k)
                    rb = _find(parent, q)
                    if ra == rb:
                        continue
                    da = max(rmax[ra] - rmin[ra], cmax[ra] - cmin[ra]) + 1
                    db = max(rmax[rb] - rmin[rb], cmax[rb] - cmin[rb]) + 1
                    if da >= size_a_px:
                        n_a -= 1
                    if db >= size_a_px:
                        n_a -= 1
                    if da >= size_b_px:
                        n_b -= 1
                    if db >= size_b_px:
                        n_b -= 1
                    ra = _union(parent, size, rmin, rmax, cmin, cmax, ra, rb)
                    dm = max(rmax[ra] - rmin[ra], cmax[ra] - cmin[ra]) + 1
                    if dm >= size_a_px:
                        n_a += 1
                    if dm >= size_b_px:
                        n_b += 1
                    n_all -= 1
        counts_all[level] = n_all
        counts_a[level] = n_a
        counts_b[level] = n_b
    return counts_all, counts_a, counts_b


@numba.njit(cache=True, nogil=True)
def low_object(
    image: np.ndarray, points: np.ndarray, low_dn: int, diameter_px: int
) -> tuple[int, int, int, int, int, np.ndarray]:  # pragma: no cover - compiled
    """Label ``image >= low_dn`` (8-connected) with a union-find over its pixels in raster order.

    Parameters
    ----------
    image : (H, W) uint8.
    points : (N, 2) int32 (column, row) of every pixel ``>= low_dn``, in raster order (as
        `cv2.findNonZero` lists them): the walk visits the few per cent of a frame that are
        foreground, not every pixel.
    low_dn : the low threshold T.
    diameter_px : the trash diameter D (larger bounding-box side, px).

    Returns
    -------
    n_big, r0, r1, c0, c1, mask : the number of components of diameter ``>= D``; when it is
    one, that component's bounding box (inclusive rows and columns) and its (r1-r0+1, c1-c0+1)
    bool mask; when it is more, zeros and the (H, W) mask of all of them; else zeros and a
    (0, 0) mask.
    """
    h, w = image.shape
    n = points.shape[0]
    # Only foreground entries are ever read, so the index needs no initial fill.
    index = np.empty(h * w, np.int32)
    parent = np.empty(n, np.int64)
    size = np.empty(n, np.int64)
    rmin = np.empty(n, np.int64)
    rmax = np.empty(n, np.int64)
    cmin = np.empty(n, np.int64)
    cmax = np.empty(n, np.int64)
    for k in range(n):
        c = int(points[k, 0])
        r = int(points[k, 1])
        index[r * w + c] = k
        parent[k] = k
        size[k] = 1
        rmin[k] = r
        rmax[k] = r
        cmin[k] = c
        cmax[k] = c
        for dr, dc in ((0, -1), (-1, -1), (-1, 0), (-1, 1)):
            rr = r + dr
            cc = c + dc
            if rr < 0 or cc < 0 or cc >= w or image[rr, cc] < low_dn:
                continue
            ra = _find(parent, k)
            rb = _find(parent, int(index[rr * w + cc]))
            if ra == rb:
                continue
            _union(parent, size, rmin, rmax, cmin, cmax, ra, rb)
    n_big = 0
    big = -1
    for i in range(n):
        if parent[i] == i and max(rmax[i] - rmin[i], cmax[i] - cmin[i]) + 1 >= diameter_px:
            n_big += 1
            big = i
    if n_big == 0:
        return n_big, 0, 0, 0, 0, np.zeros((0, 0), np.bool_)
    if n_big > 1:
        every = np.zeros((h, w), np.bool_)
        for k in range(n):
            root = _find(parent, k)
            if max(rmax[root] - rmin[root], cmax[root] - cmin[root]) + 1 >= diameter_px:
                every[points[k, 1], points[k, 0]] = True
        return n_big, 0, 0, 0, 0, every
    r0, r1, c0, c1 = rmin[big], rmax[big], cmin[big], cmax[big]
    mask = np.zeros((r1 - r0 + 1, c1 - c0 + 1), np.bool_)
    for k in range(n):
        if _find(parent, k) == big:
            mask[points[k, 1] - r0, points[k, 0] - c0] = True
    return n_big, r0, r1, c0, c1, mask


@numba.njit(cache=True, nogil=True)
def fill_small_holes(mask: np.ndarray, max_area_px: int) -> int:  # pragma: no cover - compiled
    """Fill the small holes of a mask whose outside is already marked, in place.

    Parameters
    ----------
    mask : (H, W) uint8; 1 the object, 2 the background connected to the outside, 0 the rest
        (the holes). Every 4-connected region of 0 of at most ``max_area_px`` pixels becomes 1,
        every larger one 2.

    Returns
    -------
    The number of pixels filled.
    """
    h, w = mask.shape
    region = np.empty(0, np.int64)
    filled = 0
    for r0 in range(h):
        for c0 in range(w):
            if mask[r0, c0] != 0:
                continue
            if region.size == 0:
                region = np.empty(h * w, np.int64)
            # Breadth-first over the hole; 3 marks a pixel queued.
            mask[r0, c0] = 3
            region[0] = r0 * w + c0
            end = 1
            k = 0
            while k < end:
                r = region[k] // w
                c = region[k] - r * w
                k += 1
                for rr, cc in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
                    if 0 <= rr < h and 0 <= cc < w and mask[rr, cc] == 0:
                        mask[rr, cc] = 3
                        region[end] = rr * w + cc
                        end += 1
            value = 1 if end <= max_area_px else 2
            if value == 1:
                filled += end
            for j in range(end):
                r = region[j] // w
                mask[r, region[j] - r * w] = value
    return filled
