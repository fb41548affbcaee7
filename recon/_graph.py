"""Compiled skeleton-graph kernel: redundant pixels, nodes and traced paths in one pass.

The same graph as `recon.skeleton`'s Python reference (`_Graph.from_skeleton`), visiting the
same pixels in the same order, so node numbers, edge order and paths are identical; only the
skeleton's own pixels are touched (no full-frame filters on the bounding box).
Numba caches the compiled code in ``NUMBA_CACHE_DIR`` (the test script sets ``.numba_cache``).
"""

from __future__ import annotations

import numba
import numpy as np

# (dr, dc) of the 8-neighbour ring, clockwise from the top left: bit k of a pattern code.
_RING_R = np.array([-1, -1, -1, 0, 1, 1, 1, 0], np.int64)
_RING_C = np.array([-1, 0, 1, 1, 1, 0, -1, -1], np.int64)
# Row-major steps, the order in which the reference looks for a path's next pixel.
_STEP_R = np.array([-1, -1, -1, 0, 0, 1, 1, 1], np.int64)
_STEP_C = np.array([-1, 0, 1, -1, 1, -1, 0, 1], np.int64)


@numba.njit(cache=True, nogil=True)
def _count(skel: np.ndarray, r: int, c: int) -> int:  # pragma: no cover - compiled
    n = 0
    for k in range(8):
        n += skel[r + _RING_R[k], c + _RING_C[k]] != 0
    return n


@numba.njit(cache=True, nogil=True)
def _root(parent: np.ndarray, i: int) -> int:  # pragma: no cover - compiled
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


@numba.njit(cache=True, nogil=True)
def trace_graph(skeleton: np.ndarray, simple: np.ndarray):  # pragma: no cover - compiled
    """Nodes and paths of a (H, W) one-pixel skeleton, on its bounding box with a zero border.

    Parameters
    ----------
    skeleton : (H, W) uint8, nonzero on the skeleton (not modified); not empty.
    simple : (256,) bool, which 8-neighbour pattern codes make a pixel simple.

    Returns
    -------
    origin : (2,) int64 row and column of the bounding box's first pixel; every pixel below is
        in the padded box, i.e. at (row, column) - origin + 1.
    junction_rc : (J, 2) int64 pixels with three or more neighbours, row-major order.
    junction_label : (J,) int64 their cluster (0-based, numbered as cv2.connectedComponents).
    end_rc : (N_end, 2) int64 pixels with at most one neighbour, row-major order (node ids
        follow the clusters').
    edge_nodes : (E, 2) int64 node ids at the start and end of each path.
    offsets : (E + 1,) int64 where each path starts in ``path_rc``.
    path_rc : (P, 2) int64 the paths' pixels, node pixel to node pixel.
    loose : pixels on closed loops without nodes (left out).
    """
    rows, cols = skeleton.shape
    r0, r1, c0, c1 = rows, -1, cols, -1
    for r in range(rows):
        for c in range(cols):
            if skeleton[r, c]:
                r0 = min(r0, r)
                r1 = max(r1, r)
                c0 = min(c0, c)
                c1 = max(c1, c)
    h, w = r1 - r0 + 3, c1 - c0 + 3
    skel = np.zeros((h, w), np.uint8)
    for r in range(r0, r1 + 1):
        for c in range(c0, c1 + 1):
            if skeleton[r, c]:
                skel[r - r0 + 1, c - c0 + 1] = 1
    n_on = 0
    for r in range(h):
        for c in range(w):
            if skel[r, c]:
                n_on += 1
    on = np.empty(n_on, np.int64)
    k = 0
    for r in range(h):
        for c in range(w):
            if skel[r, c]:
                on[k] = r * w + c
                k += 1
    # Redundant pixels: simple ones among those with >= 3 neighbours, swept until none is left.
    cand = np.empty(n_on, np.int64)
    n_cand = 0
    for i in range(n_on):
        r, c = on[i] // w, on[i] % w
        if _count(skel, r, c) >= 3:
            cand[n_cand] = on[i]
            n_cand += 1
    changed = True
    while changed:
        changed = False
        for i in range(n_cand):
            r, c = cand[i] // w, cand[i] % w
            if not skel[r, c]:
                continue
            code = 0
            for b in range(8):
                if skel[r + _RING_R[b], c + _RING_C[b]]:
                    code |= 1 << b
            if simple[code]:
                skel[r, c] = 0
                changed = True
    # Node pixels, in the reference's order: junction pixels then end pixels, row-major each.
    n_j = 0
    n_e = 0
    kept = 0
    for i in range(n_on):
        r, c = on[i] // w, on[i] % w
        if skel[r, c]:
            on[kept] = on[i]
            kept += 1
    on = on[:kept]
    count = np.empty(kept, np.int64)
    for i in range(kept):
        count[i] = _count(skel, on[i] // w, on[i] % w)
        if count[i] >= 3:
            n_j += 1
        elif count[i] <= 1:
            n_e += 1
    node_pix = np.empty(n_j + n_e, np.int64)  # raster index of each node pixel, node_at order
    a = 0
    e = n_j
    for i in range(kept):
        if count[i] >= 3:
            node_pix[a] = on[i]
            a += 1
        elif count[i] <= 1:
            node_pix[e] = on[i]
            e += 1
    # Clusters of 8-adjacent junction pixels, labelled in order of their first pixel.
    parent = np.arange(n_j)
    junctions = node_pix[:n_j]  # sorted (row-major)
    for i in range(n_j):
        r, c = junctions[i] // w, junctions[i] % w
        for b in range(8):
            q = (r + _RING_R[b]) * w + c + _RING_C[b]
            j = np.searchsorted(junctions, q)
            if j < n_j and junctions[j] == q:
                ri, rj = _root(parent, i), _root(parent, j)
                if ri != rj:
                    parent[max(ri, rj)] = min(ri, rj)
    # Numbered as cv2.connectedComponents (the reference) numbers them: by the first 2x2 block
    # of each in its block-wise scan (two rows at a time, left to right).
    first_block = np.full(n_j, np.iinfo(np.int64).max, np.int64)
    for i in range(n_j):
        ri = _root(parent, i)
        block = (junctions[i] // w // 2) * w + junctions[i] % w // 2
        first_block[ri] = min(first_block[ri], block)
    roots = np.flatnonzero(first_block < np.iinfo(np.int64).max)
    root_label = np.full(n_j, -1, np.int64)
    by_block = roots[np.argsort(first_block[roots])]
    for k in range(by_block.size):
        root_label[by_block[k]] = k
    n_clusters = by_block.size
    label = np.empty(n_j, np.int64)
    for i in range(n_j):
        label[i] = root_label[_root(parent, i)]
    # Node id of each node pixel, looked up by raster index.
    order = np.argsort(node_pix)
    sorted_pix = node_pix[order]
    node_of = np.empty(n_j + n_e, np.int64)
    for i in range(n_j + n_e):
        node_of[i] = label[i] if i < n_j else n_clusters + (i - n_j)
    # Trace: from each node pixel, each step onto the skeleton starts a path (or is a direct
    # node-to-node edge, taken once per pixel pair: from the pixel first in node order).
    visited = np.zeros(kept, np.bool_)
    max_edges = 8 * (n_j + n_e) + 1
    edge_nodes = np.empty((max_edges, 2), np.int64)
    offsets = np.zeros(max_edges + 1, np.int64)
    path = np.empty(kept + 2 * max_edges, np.int64)
    n_edges = 0
    n_path = 0
    n_visited = 0
    for i in range(n_j + n_e):
        p = node_pix[i]
        src = node_of[i]
        r, c = p // w, p % w
        for s in range(8):
            q = (r + _STEP_R[s]) * w + c + _STEP_C[s]
            if not skel[q // w, q % w]:
                continue
            jn = np.searchsorted(sorted_pix, q)
            if jn < sorted_pix.size and sorted_pix[jn] == q:
                other = order[jn]
                if node_of[other] != src and other > i:
                    edge_nodes[n_edges, 0] = src
                    edge_nodes[n_edges, 1] = node_of[other]
                    path[n_path] = p
                    path[n_path + 1] = q
                    n_path += 2
                    n_edges += 1
                    offsets[n_edges] = n_path
                continue
            qi = np.searchsorted(on, q)
            if visited[qi]:
                continue
            start = n_path
            path[n_path] = p
            path[n_path + 1] = q
            n_path += 2
            visited[qi] = True
            n_visited += 1
            prev, cur = p, q
            while True:
                nxt = -1
                cr, cc = cur // w, cur % w
                for t in range(8):
                    cand = (cr + _STEP_R[t]) * w + cc + _STEP_C[t]
                    if cand != prev and skel[cand // w, cand % w]:
                        nxt = cand
                        break
                if nxt < 0:
                    n_path = start  # a dead end without a node: no edge (as the reference)
                    break
                path[n_path] = nxt
                n_path += 1
                jn = np.searchsorted(sorted_pix, nxt)
                if jn < sorted_pix.size and sorted_pix[jn] == nxt:
                    edge_nodes[n_edges, 0] = src
                    edge_nodes[n_edges, 1] = node_of[order[jn]]
                    n_edges += 1
                    offsets[n_edges] = n_path
                    break
                ni = np.searchsorted(on, nxt)
                visited[ni] = True
                n_visited += 1
                prev, cur = cur, nxt
    junction_rc = np.empty((n_j, 2), np.int64)
    for i in range(n_j):
        junction_rc[i, 0] = junctions[i] // w
        junction_rc[i, 1] = junctions[i] % w
    end_rc = np.empty((n_e, 2), np.int64)
    for i in range(n_e):
        end_rc[i, 0] = node_pix[n_j + i] // w
        end_rc[i, 1] = node_pix[n_j + i] % w
    path_rc = np.empty((n_path, 2), np.int64)
    for i in range(n_path):
        path_rc[i, 0] = path[i] // w
        path_rc[i, 1] = path[i] % w
    loose = kept - (n_j + n_e) - n_visited
    origin = np.array([r0, c0], np.int64)
    return (origin, junction_rc, label, end_rc, edge_nodes[:n_edges].copy(),
            offsets[: n_edges + 1].copy(), path_rc, loose)  # fmt: skip
