"""One-pixel skeletons and their graph view: end points, branch points, pruned spurs (III.A).

The paper thins with "the thinning method described in [17]" and prunes with "the pruning
method presented in [18]"; our copy of the paper lacks its reference list, so we stand in
for them with what is standard and checked here:

- [17], thinning: Zhang-Suen parallel thinning as `skimage.morphology.skeletonize` does it
  (the default; scikit-image's Lee method, 3D-capable, as an option). It is the classic
  one-pixel-wide, 8-connected, topology-preserving thinning of the period. A compiled kernel
  (`recon._thin`) gives scikit-image's skeleton pixel for pixel, visiting only the mask's
  border pixels: about 3 ms a full-resolution view against 15-20 ms for scikit-image on the
  mask's bounding box.
- [18], pruning: iterative spur removal on the skeleton graph. A spur is an edge from an end
  point to a branch point shorter than ``spur_px``; each round removes the shortest spur at
  every branch point, dissolves branch points left with two edges (rejoining the paths), and
  repeats until nothing changes. Removing only the shortest spur per branch point keeps the
  longer prong of the fork a thinning leaves at a blunt fibre end, so true fibre ends survive.

End and branch points come from one 3x3 neighbour count (what the hit-and-miss kernels of the
paper find): end points have one skeleton neighbour, branch points three or more. Before the
count, simple pixels among those with three or more neighbours (the 4-connected staircase
corners thinning leaves, extra pixels of a thick branch point) are deleted, so three or more
neighbours means paths really meet there. Adjacent branch pixels form one cluster (one node).
Edge lengths are measured on the path smoothed with a Gaussian of ``sigma = 2 px`` (ends held
by point reflection), which removes the staircase inflation of 8-connected paths (a digital
line at 22.5 degrees counts 8 % long pixel by pixel).

The pixels are walked by a compiled kernel (`recon._graph`); the Python walk of
`_Graph.from_skeleton` stays as the reference it equals. skan's `Skeleton` builds a different
graph (every junction pixel a node, no pruning) and compiles its kernels anew in every process;
`scripts/bench_graph.py` measures the three.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from functools import cached_property
from typing import Literal

import cv2
import numpy as np
from scipy.ndimage import gaussian_filter1d

from recon._graph import trace_graph
from recon._thin import removal_table, thin_in_place
from recon.params import Thinning

logger = logging.getLogger("fiberbond.skeleton")

GraphMethod = Literal["compiled", "python"]
_NEIGHBOURS = np.array([[1, 1, 1], [1, 0, 1], [1, 1, 1]], np.uint8)
_STEPS = tuple((dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if dr or dc)
LENGTH_SIGMA_PX = 2.0
_REMOVAL = removal_table()


@dataclass(frozen=True)
class SkeletonGraph:
    """A skeleton as a graph: nodes are end points and branch-point clusters, edges pixel paths.

    Pixels are ``[u, v]`` (column, row) pixel centres as float64. Path ``i`` runs from the
    pixel of node ``edges[i, 0]`` to the pixel of node ``edges[i, 1]``, both included; a
    branch-point cluster of several pixels is represented by the one nearest its centroid, and
    paths reach it across the cluster.
    """

    nodes_px: np.ndarray  # (N, 2) float64 [u, v], one pixel per node (nearest its centroid)
    edges: np.ndarray  # (E, 2) int64 node indices
    paths_px: tuple[np.ndarray, ...]  # E arrays, each (K, 2) float64 [u, v]
    lengths_px: np.ndarray  # (E,) float64, smoothed path lengths

    @cached_property
    def degrees(self) -> np.ndarray:
        """(N,) int64 number of edge ends at each node (a loop counts twice)."""
        return np.bincount(self.edges.ravel(), minlength=len(self.nodes_px)).astype(np.int64)

    @cached_property
    def end_nodes(self) -> np.ndarray:
        """(n_end,) int64 indices of the nodes with one edge: the end points."""
        return np.flatnonzero(self.degrees == 1)

    @cached_property
    def branch_nodes(self) -> np.ndarray:
        """(n_branch,) int64 indices of the nodes with three or more edges: the branch points."""
        return np.flatnonzero(self.degrees >= 3)

    def to_mask(self, shape: tuple[int, int]) -> np.ndarray:
        """Rasterise the graph's pixels into a (H, W) bool skeleton image of ``shape``."""
        mask = np.zeros(shape, bool)
        for path in (*self.paths_px, self.nodes_px):
            ij = np.round(path).astype(np.int64)
            mask[ij[:, 1], ij[:, 0]] = True
        return mask


def thin(mask: np.ndarray, *, method: Thinning = "zhang") -> np.ndarray:
    """Thin a (H, W) bool mask to a one-pixel-wide 8-connected skeleton (the paper's [17]).

    ``"zhang"`` is the compiled kernel of `recon._thin`, pixel for pixel
    `skimage.morphology.skeletonize`'s Zhang-Suen; ``"lee"`` is scikit-image's Lee thinning.
    """
    out = np.zeros(mask.shape, bool)
    rows = np.flatnonzero(mask.any(axis=1))
    if not len(rows):
        return out
    r0, r1 = rows[0], rows[-1] + 1
    cols = np.flatnonzero(mask[r0:r1].any(axis=0))
    c0, c1 = cols[0], cols[-1] + 1
    if method == "zhang":
        h, w = r1 - r0 + 2, c1 - c0 + 2
        buffer = np.zeros(-(-h * w // 8) * 8, np.uint8)
        work = buffer[: h * w].reshape(h, w)
        work[1:-1, 1:-1] = mask[r0:r1, c0:c1]
        thin_in_place(buffer, w, _REMOVAL)
        out[r0:r1, c0:c1] = work[1:-1, 1:-1].view(bool)
        return out
    from skimage.morphology import skeletonize  # only Lee's method needs scikit-image

    r0, c0 = max(r0 - 1, 0), max(c0 - 1, 0)
    r1, c1 = min(r1 + 1, mask.shape[0]), min(c1 + 1, mask.shape[1])
    out[r0:r1, c0:c1] = skeletonize(mask[r0:r1, c0:c1].astype(bool), method=method)
    return out


def neighbour_counts(skeleton: np.ndarray) -> np.ndarray:
    """Return the (H, W) uint8 number of 8-neighbours on the skeleton (0 off the skeleton)."""
    nb = cv2.filter2D(
        skeleton.view(np.uint8) if skeleton.dtype == bool else skeleton.astype(np.uint8),
        -1,
        _NEIGHBOURS,
        borderType=cv2.BORDER_CONSTANT,
    )
    return nb * skeleton.astype(np.uint8)


def skeleton_graph(
    skeleton: np.ndarray, *, spur_px: float, method: GraphMethod = "compiled"
) -> SkeletonGraph:
    """Build the pruned graph of a (H, W) bool one-pixel skeleton (the paper's [18]).

    Parameters
    ----------
    skeleton : (H, W) bool, one pixel wide.
    spur_px : edges from an end point to a branch point shorter than this are spurs.
    method : "compiled" (numba, `recon._graph`) or "python", the reference it equals.

    Returns
    -------
    SkeletonGraph
    """
    if method == "compiled":
        image = np.ascontiguousarray(skeleton, dtype=bool)
        if not image.any():
            return _Graph().freeze()
        work, (row0, col0) = _Graph.from_trace(image.view(np.uint8))
    else:
        if not skeleton.any():
            return _Graph().freeze()
        rows = np.flatnonzero(skeleton.any(axis=1))
        cols = np.flatnonzero(skeleton.any(axis=0))
        row0, col0 = int(rows[0]), int(cols[0])
        work = _Graph.from_skeleton(skeleton[row0 : rows[-1] + 1, col0 : cols[-1] + 1])
    work.prune(spur_px)
    return work.freeze(offset_uv=(float(col0), float(row0)))


def path_length_px(path_px: np.ndarray, *, sigma_px: float = LENGTH_SIGMA_PX) -> float:
    """Length of a pixel path (K, 2) smoothed by a Gaussian, without staircase inflation."""
    path = np.asarray(path_px, np.float64)
    if len(path) < 3:
        return float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
    k = min(len(path) - 1, int(np.ceil(3 * sigma_px)))
    # Point reflection about each end keeps straight paths straight up to their end pixels.
    before = 2 * path[0] - path[k:0:-1]
    after = 2 * path[-1] - path[-2 : -k - 2 : -1]
    padded = np.concatenate([before, path, after])
    smooth = gaussian_filter1d(padded, sigma_px, axis=0, mode="nearest")[k : k + len(path)]
    return float(np.sum(np.linalg.norm(np.diff(smooth, axis=0), axis=1)))


_RING = ((-1, -1), (-1, 0), (-1, 1), (0, 1), (1, 1), (1, 0), (1, -1), (0, -1))


def _simple_table() -> np.ndarray:
    """(256,) bool: is the centre of this 8-neighbour pattern a simple, non-end point?

    Simple: its neighbours form one 8-connected component and the background among them one
    4-connected component touching it (removing it changes no connectivity and opens or closes
    no hole).
    """
    table = np.zeros(256, bool)
    for code in range(256):
        on = [k for k in range(8) if code >> k & 1]
        off = [k for k in range(8) if not code >> k & 1]
        fg = _components(on, lambda a, b: max(abs(a[0] - b[0]), abs(a[1] - b[1])) == 1)
        four = [k for k in off if 0 in _RING[k]]
        bg = _components(off, lambda a, b: abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1)
        touching = {bg[k] for k in four}
        table[code] = len(on) >= 2 and len(set(fg.values())) == 1 and len(touching) == 1
    return table


def _components(members, adjacent) -> dict[int, int]:
    label = {k: k for k in members}
    for a in members:
        for b in members:
            if a < b and adjacent(_RING[a], _RING[b]):
                old, new = label[b], label[a]
                label = {k: (new if v == old else v) for k, v in label.items()}
    return label


_SIMPLE = _simple_table()


def _drop_redundant(skel: np.ndarray) -> None:
    """Delete, in place, simple pixels among those with three or more skeleton neighbours.

    They are the 4-connected corners (staircase steps) thinning leaves and the extra pixels of
    a thick branch point; each would read as a spurious branch point. Ends are never touched.
    """
    candidates = [(int(r), int(c)) for r, c in np.argwhere(neighbour_counts(skel) >= 3)]
    changed = True
    while changed:
        changed = False
        for r, c in candidates:
            if not skel[r, c]:
                continue
            code = 0
            for k, (dr, dc) in enumerate(_RING):
                if skel[r + dr, c + dc]:
                    code |= 1 << k
            if _SIMPLE[code]:
                skel[r, c] = False
                changed = True


def _bridge(a: tuple[int, int], b: tuple[int, int]) -> list[tuple[int, int]]:
    """Pixels strictly between two pixels of one branch-point cluster, 8-connected."""
    n = max(abs(b[0] - a[0]), abs(b[1] - a[1]))
    return [
        (round(a[0] + (b[0] - a[0]) * k / n), round(a[1] + (b[1] - a[1]) * k / n))
        for k in range(1, n)
    ]


class _Graph:
    """Mutable graph used while pruning; `freeze` gives the `SkeletonGraph`."""

    def __init__(self) -> None:
        self.node_rc: dict[int, tuple[int, int]] = {}
        self.edge_ends: dict[int, tuple[int, int]] = {}
        self.edge_path: dict[int, list[tuple[int, int]]] = {}
        self.edge_len: dict[int, float] = {}
        self.adj: dict[int, set[int]] = {}
        self._next_edge = 0

    @classmethod
    def from_skeleton(cls, skeleton: np.ndarray) -> _Graph:
        graph = cls()
        skel = np.pad(skeleton.astype(bool), 1)
        _drop_redundant(skel)
        nb = neighbour_counts(skel)
        coords = np.argwhere(skel)
        counts = nb[coords[:, 0], coords[:, 1]]
        junction = (nb >= 3).view(np.uint8)
        n_clusters, cluster = cv2.connectedComponents(junction, connectivity=8)
        node_at: dict[tuple[int, int], int] = {}
        for r, c in coords[counts >= 3]:
            node_at[(int(r), int(c))] = int(cluster[r, c]) - 1
        for k, (r, c) in enumerate(coords[counts <= 1]):
            node_at[(int(r), int(c))] = n_clusters - 1 + k
        on_skeleton = {(int(r), int(c)) for r, c in coords}
        members: dict[int, list[tuple[int, int]]] = {}
        for rc, node in node_at.items():
            members.setdefault(node, []).append(rc)
        graph._place_nodes(members)
        visited: set[tuple[int, int]] = set()
        seen_pairs: set[frozenset[tuple[int, int]]] = set()
        for (r, c), a in node_at.items():
            for dr, dc in _STEPS:
                q = (r + dr, c + dc)
                if q not in on_skeleton:
                    continue
                if q in node_at:
                    pair = frozenset(((r, c), q))
                    if node_at[q] != a and pair not in seen_pairs:
                        seen_pairs.add(pair)
                        graph.add_edge(a, node_at[q], [(r, c), q])
                    continue
                if q in visited:
                    continue
                path = [(r, c), q]
                visited.add(q)
                prev, cur = (r, c), q
                while True:
                    nxt = None
                    for sr, sc in _STEPS:
                        cand = (cur[0] + sr, cur[1] + sc)
                        if cand != prev and cand in on_skeleton:
                            nxt = cand
                            break
                    if nxt is None:
                        break
                    path.append(nxt)
                    if nxt in node_at:
                        graph.add_edge(a, node_at[nxt], path)
                        break
                    visited.add(nxt)
                    prev, cur = cur, nxt
        loose = len(on_skeleton) - len(node_at) - len(visited)
        if loose:
            logger.debug("%d skeleton pixels on closed loops without nodes are left out", loose)
        graph._unpad()
        return graph

    @classmethod
    def from_trace(cls, skeleton: np.ndarray) -> tuple[_Graph, tuple[int, int]]:
        """`from_skeleton` of the bounding box of a (H, W) uint8 skeleton, by the compiled kernel.

        Returns the graph and the box's first (row, column) in ``skeleton``.
        """
        graph = cls()
        origin, junction_rc, label, end_rc, edge_nodes, offsets, path_rc, loose = trace_graph(
            skeleton, _SIMPLE
        )
        members: dict[int, list[tuple[int, int]]] = {}
        for (r, c), node in zip(junction_rc.tolist(), label.tolist(), strict=True):
            members.setdefault(node, []).append((r, c))
        n_clusters = len(members)
        for k, (r, c) in enumerate(end_rc.tolist()):
            members[n_clusters + k] = [(r, c)]
        graph._place_nodes(members)
        pixels = [(r, c) for r, c in path_rc.tolist()]
        for (a, b), start, stop in zip(
            edge_nodes.tolist(), offsets[:-1].tolist(), offsets[1:].tolist(), strict=True
        ):
            graph.add_edge(a, b, pixels[start:stop])
        if loose:
            logger.debug("%d skeleton pixels on closed loops without nodes are left out", loose)
        graph._unpad()
        return graph, (int(origin[0]), int(origin[1]))

    def _place_nodes(self, members: dict[int, list[tuple[int, int]]]) -> None:
        """Give each node, in ``members`` order, the member pixel nearest its centroid."""
        for node, pixels in members.items():
            arr = np.array(pixels, np.float64)
            best = int(np.argmin(np.sum((arr - arr.mean(axis=0)) ** 2, axis=1)))
            self.node_rc[node] = pixels[best]
            self.adj[node] = set()

    def _unpad(self) -> None:
        """Back to the coordinates of the unpadded skeleton."""
        self.node_rc = {k: (r - 1, c - 1) for k, (r, c) in self.node_rc.items()}
        self.edge_path = {k: [(r - 1, c - 1) for r, c in p] for k, p in self.edge_path.items()}

    def add_edge(self, a: int, b: int, path: list[tuple[int, int]]) -> int:
        # Paths run from node pixel to node pixel, through the cluster where they leave one.
        first, last = self.node_rc[a], self.node_rc[b]
        if path[0] != first:
            path = [first, *_bridge(first, path[0]), *path]
        if path[-1] != last:
            path = [*path, *_bridge(path[-1], last), last]
        e = self._next_edge
        self._next_edge += 1
        self.edge_ends[e] = (a, b)
        self.edge_path[e] = path
        self.edge_len[e] = path_length_px(np.array(path, np.float64))
        self.adj[a].add(e)
        self.adj[b].add(e)
        return e

    def remove_edge(self, e: int) -> None:
        a, b = self.edge_ends.pop(e)
        del self.edge_path[e], self.edge_len[e]
        self.adj[a].discard(e)
        self.adj[b].discard(e)

    def degree(self, node: int) -> int:
        return sum(2 if self.edge_ends[e][0] == self.edge_ends[e][1] else 1 for e in self.adj[node])

    def other(self, e: int, node: int) -> int:
        a, b = self.edge_ends[e]
        return b if a == node else a

    def dissolve(self, node: int) -> None:
        """Join the two edges of a degree-2 node (two distinct edges, not a loop) into one."""
        e1, e2 = sorted(self.adj[node])
        p1 = self.edge_path[e1] if self.edge_ends[e1][1] == node else self.edge_path[e1][::-1]
        p2 = self.edge_path[e2] if self.edge_ends[e2][0] == node else self.edge_path[e2][::-1]
        a, b = self.other(e1, node), self.other(e2, node)
        self.remove_edge(e1)
        self.remove_edge(e2)
        self.add_edge(a, b, p1 + _bridge(p1[-1], p2[0]) + (p2[1:] if p2[0] == p1[-1] else p2))
        del self.adj[node], self.node_rc[node]

    def prune(self, spur_px: float) -> None:
        changed = True
        while changed:
            changed = False
            for e in [e for e, (a, b) in self.edge_ends.items() if a == b]:
                if self.edge_len[e] < spur_px:
                    self.remove_edge(e)
                    changed = True
            changed |= self._dissolve_all()
            for node in [n for n in self.adj if self.degree(n) >= 3]:
                spurs = [
                    e
                    for e in self.adj[node]
                    if self.edge_len[e] < spur_px
                    and self.other(e, node) != node
                    and self.degree(self.other(e, node)) == 1
                ]
                if spurs and self.degree(node) >= 3:
                    e = min(spurs, key=lambda k: (self.edge_len[k], k))
                    tip = self.other(e, node)
                    self.remove_edge(e)
                    del self.adj[tip], self.node_rc[tip]
                    changed = True
            changed |= self._dissolve_all()
        for node in [n for n in self.adj if not self.adj[n]]:
            if len(self.adj) > 1:
                del self.adj[node], self.node_rc[node]

    def _dissolve_all(self) -> bool:
        done = False
        for node in list(self.adj):
            if node in self.adj and len(self.adj[node]) == 2 and self.degree(node) == 2:
                self.dissolve(node)
                done = True
        return done

    def freeze(self, offset_uv: tuple[float, float] = (0.0, 0.0)) -> SkeletonGraph:
        shift = np.array(offset_uv, np.float64)
        order = sorted(self.node_rc)
        index = {n: i for i, n in enumerate(order)}
        nodes = np.array([self.node_rc[n][::-1] for n in order], np.float64).reshape(-1, 2)
        keys = sorted(self.edge_ends)
        edges = np.array(
            [[index[self.edge_ends[e][0]], index[self.edge_ends[e][1]]] for e in keys], np.int64
        ).reshape(-1, 2)
        paths = tuple(np.array(self.edge_path[e], np.float64)[:, ::-1] + shift for e in keys)
        lengths = np.array([self.edge_len[e] for e in keys], np.float64)
        return SkeletonGraph(
            nodes_px=nodes + shift, edges=edges, paths_px=paths, lengths_px=lengths
        )
