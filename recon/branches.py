"""Legality checks and branch sorting of a bond skeleton (III.A end, III.B first half, Eq. 5).

A legal skeleton has four end points and one or two branch points no further apart than the
maximum fibre width ``W``. Branch points (after pruning) closer than ``W`` form one crossing;
three or more of them in one crossing (a small cycle at a messy overlap) are merged into a
single branch point at their mean.

The paper's limit W suits crossings near 90 degrees; at shallow angles the two branch points
of one crossing lie much further apart. ``gap_rule="width"``, the workbench's default
(`recon.params.PreprocessConfig.gap_rule`), bounds their distance by the geometry of the
crossing, derived here for two straight ribbons F and F' of widths w1 and w2 whose centrelines
cross at the acute angle theta (directions d1, d2):

- They overlap in a parallelogram with sides a = w2 / sin(theta) along d1 and b =
  w1 / sin(theta) along d2. Its two acute corners (angle theta) are where the two acute dark
  wedges between the arms end; they are the ends of the long diagonal D = a d1 + b d2,
  |D| = sqrt(a^2 + b^2 + 2 a b cos(theta)). The obtuse corners end the short diagonal.
- Medial axis of the union: each arm's centreline is medial in to the foot of the acute corner
  next to it on that centreline (there the arm's inscribed disk of radius w/2 first touches
  the corner); from the foot a parabola (equidistant from the corner and the far edge) leads
  into the overlap, and the two branch points are the points equidistant from one acute corner
  and from the two edges (or obtuse corners) beyond it. For equal widths they are
  |D| (1 - sin(theta/2)) / (1 + sin(theta/2)) apart; at 90 degrees they meet in the centre.
- The thinning does not follow those parabolas (the ligatures of the reflex corners): Zhang-Suen
  runs each arm straight along its centreline nearly to the foot and branches there (seen on
  synthetic bonds at 20-40 degrees: the branch points 0.75-1.25 times the feet's distance
  apart, about twice the medial axis's; the excess over 1 is the wedge fill below). The
  branch points therefore lie between the medial ones and the feet, and the feet bound them:
  the feet of the two acute corners on F's centreline are D . d1 = (w2 + w1 cos(theta)) /
  sin(theta) apart, on F''s D . d2 = (w1 + w2 cos(theta)) / sin(theta); the larger is
  (w_max + w_min cos(theta)) / sin(theta) (`crossing_gap_px`).
- The image's blur, the denoising and the mask's majority smoothing close an acute wedge where
  it is narrower than about 2 r (``corner_fill``): its corner moves out along the bisector by
  r / sin(theta/2), each foot by r cot(theta/2), so the bound grows by 2 r cot(theta/2).
- Pixels: each branch point is one pixel of its cluster and each foot is located to about a
  pixel: `GAP_TOLERANCE_PX` more.
- Each corner's foot is half of that, (w_max + w_min cos(theta)) / (2 sin(theta)) +
  r cot(theta/2) (`corner_foot_px`), so a crossing whose two acute wedges differ is bounded
  by the sum of its two corners' own terms. They differ where a fibre bends inside the
  overlap: a kink just past the crossing, or a curl that turns it along the other, leaves it
  running beside the other fibre at a few degrees, and that wedge closes (blur and smoothing
  fill it where it is narrower than 2 r) far out along them (seen on synthetic bond 9907
  b0048: crossing at 40 degrees, one arm then 4-8 degrees from the other over 200 µm, its
  branch points 102-110 px apart, the wedges measured 6-9 and 45-50 degrees). Where the
  crossing has two branch points each holding one arm of F and one of F' whose rays meet at
  an acute angle (`_wedge_angles`, the arms' tangents from ``direction_px`` to twice that out),
  each corner takes the smaller of its wedge's angle and the chord angle (floored at
  `MIN_WIDTH_RULE_DEG` as before), and a wedge is taken no shallower than the arms' tangents
  resolve (`wedge_floor_rad`, about 5.6 degrees at 50 µm). So the bound is never below the
  chord rule's; an H (its two arms at a branch point continue one fibre, an obtuse ray angle)
  and two junctions whose wedges are each as steep as the chords keep the chord bound.
  What the mask cannot tell apart: two fibres each ending on a third at a few degrees, or two
  fibres lying along each other without crossing, look like such a crossing.

The widths are the mask's own (twice the distance transform along each fibre's arms, clear of
the crossing and of the tips, `fibre_widths_px`): the skeleton is the mask's, so a dim fibre
thresholded narrow has its branch points correspondingly closer. theta is the angle between
F and F' from the chords through the crossing between opposite arms (`_crossing_angle`), no
less than `MIN_WIDTH_RULE_DEG` (the bound grows as 1 / sin). The limit is never less than W, so
every crossing the paper accepts stays legal; an H-shaped skeleton (two junctions) whose branch
points lie further apart than the bound is still refused. ``gap_rule="paper"`` is the literal
limit W (it rejected 12-15 % of legal synthetic bonds, all shallow crossings) and ``"angle"`` an
earlier compromise, W / sin(theta) but at most 2 W.

"Clockwise" is as seen in the displayed image, rows growing downward: a branch's angle is
``atan2(dv, du)`` of its direction point about the crossing, in ``[0, 2*pi)``, starting from
the horizontal pointing right (+u) and growing towards +v (down the screen), i.e. clockwise on
screen. B1 is the first branch clockwise from that horizontal. The direction point of a branch
is the pixel ``direction_px`` along it (smoothed arc length) from its branch point, not its
first pixels, which the thinning bends towards the other fibre.
"""

from __future__ import annotations

import heapq
import logging

import numpy as np

from recon.edt import background_distance_of
from recon.params import GapRule
from recon.reasons import Reason
from recon.skeleton import SkeletonGraph, path_length_px
from recon.types import BondSkeleton2D

logger = logging.getLogger("fiberbond.branches")

MIN_WIDTH_RULE_DEG = 15.0
"""The width rule's bound stops growing below this crossing angle (it grows as 1/sin)."""
GAP_TOLERANCE_PX = 3.0
"""Pixels added to the width rule's bound: a branch-point cluster is represented by one of its
pixels and the thinning places each foot to about a pixel."""


def sort_branches(
    graph: SkeletonGraph,
    *,
    max_width_px: float,
    direction_px: float,
    gap_rule: GapRule = "paper",
    binary: np.ndarray | None = None,
    corner_fill_px: float = 0.0,
) -> tuple[Reason | None, BondSkeleton2D | None]:
    """Check a skeleton graph is a legal bond and split it into B1..B4 (B5) and F, F' (Eq. 5).

    Parameters
    ----------
    graph : the pruned skeleton graph of one object.
    max_width_px : the maximum fibre width W in pixels (Table I: 50 µm).
    direction_px : arc length along each branch at which its direction is measured (px).
    gap_rule : how far apart the branch points of one crossing may be: ``"paper"``, W;
        ``"angle"``, W / sin(crossing angle), at most 2 W; ``"width"``, the distance of the
        feet of the overlap's acute corners, from the measured widths and the crossing angle,
        at least W (module docstring).
    binary : (H, W) bool, the mask that was thinned; needed by ``"width"``.
    corner_fill_px : ``"width"`` only: half-width (px) below which blur and smoothing close an
        acute dark wedge between two arms.

    Returns
    -------
    reason, bond : ``("end-points", None)`` unless there are four end points,
        ``("branch-points", None)`` unless one or two branch points no further apart than the
        gap rule allows (after merging as in the module docstring) hold the four branches;
        else ``(None, BondSkeleton2D)`` with F running from B1's free end to B3's and F' from
        B2's to B4's, and B5 from the branch point of B1 to the other.
    """
    ends = graph.end_nodes
    if len(ends) != 4:
        return "end-points", None
    junctions = graph.branch_nodes
    if len(junctions) == 0:
        return "branch-points", None
    crossing_nodes = {int(j) for j in junctions}
    arms: list[tuple[int, np.ndarray]] = []  # (branch node, path from it to the free end)
    for end in ends:
        (e,) = np.flatnonzero((graph.edges == end).any(axis=1))
        a, b = (int(x) for x in graph.edges[e])
        path = graph.paths_px[e]
        start = b if a == end else a
        if start not in crossing_nodes:
            return "branch-points", None
        arms.append((start, path[::-1] if a == end else path))
    centre = graph.nodes_px[junctions].mean(axis=0)
    angles = np.array([_angle(path, centre, direction_px) for _, path in arms])
    order = np.argsort(angles, kind="stable")
    arms = [arms[i] for i in order]
    limit = max_width_px
    if gap_rule == "angle":
        sin = abs(np.sin(_crossing_angle(arms, direction_px)))
        limit = max_width_px / max(sin, 0.5)
    elif gap_rule == "width":
        if binary is None:
            raise ValueError('gap_rule "width" needs the binary mask')
        widths = fibre_widths_px(binary, [path for _, path in arms], direction_px)
        theta = _crossing_angle(arms, direction_px)
        wedges = _wedge_angles(arms, direction_px)
        if wedges is None:
            bound = crossing_gap_px(*widths, theta, corner_fill_px=corner_fill_px)
        else:
            # Each acute corner's foot from its own wedge where that is shallower than the
            # chords say (a fibre bending inside the overlap: a kink, or a curl turning it
            # along the other), never from less than the chords' bound above 15 degrees.
            floor = wedge_floor_rad(direction_px)
            chords = max(theta_acute(theta), float(np.deg2rad(MIN_WIDTH_RULE_DEG)))
            bound = sum(
                corner_foot_px(
                    *widths,
                    min(chords, w),
                    corner_fill_px=corner_fill_px,
                    floor_rad=floor,
                )
                for w in wedges
            )
        limit = max(max_width_px, bound + GAP_TOLERANCE_PX)
    if len(_groups(graph.nodes_px[junctions], limit)) != 1:
        return "branch-points", None
    internal = [
        i for i, (a, b) in enumerate(graph.edges) if a in crossing_nodes and b in crossing_nodes
    ]
    n_edges_expected = len(crossing_nodes) - 1 + 4
    is_tree = len(graph.edges) == n_edges_expected and len(internal) == len(crossing_nodes) - 1
    if len(crossing_nodes) == 2 and not is_tree:
        logger.info("two branch points joined by %d paths: merged into one", len(internal))
    merged = len(crossing_nodes) > 2 or not is_tree
    crossing = centre
    branch_points = centre[None, :] if merged else graph.nodes_px[junctions]
    links = _Links(graph, internal)
    fiber_f = _join(arms[0], arms[2], links)
    fiber_g = _join(arms[1], arms[3], links)
    branches = [path.copy() for _, path in arms]
    if not merged and len(crossing_nodes) == 2:
        first = arms[0][0]
        second = next(n for n in crossing_nodes if n != first)
        branches.append(links.path(first, second))
        branch_points = graph.nodes_px[[first, second]]
    bond = BondSkeleton2D(
        fibers_px=(fiber_f, fiber_g),
        branches_px=tuple(branches),
        branch_points_px=np.asarray(branch_points, np.float64).copy(),
        end_points_px=np.array([path[-1] for _, path in arms], np.float64),
        crossing_px=np.asarray(crossing, np.float64).copy(),
    )
    return None, bond


def crossing_gap_px(
    width_f_px: float, width_g_px: float, angle_rad: float, *, corner_fill_px: float = 0.0
) -> float:
    """Farthest two branch points of one crossing of two ribbons can lie apart (module docstring).

    ``(w_max + w_min cos(theta)) / sin(theta) + 2 r cot(theta / 2)``: the distance of the feet
    of the overlap's two acute corners on the centreline of the narrower fibre, with each corner
    moved out by a fill of half-width ``r = corner_fill_px``; theta is taken no less than
    `MIN_WIDTH_RULE_DEG` (and its acute part).

    Parameters
    ----------
    width_f_px, width_g_px : the two fibres' widths (px).
    angle_rad : the angle between the fibres.
    corner_fill_px : half-width (px) below which an acute dark wedge is closed.
    """
    return 2.0 * corner_foot_px(width_f_px, width_g_px, angle_rad, corner_fill_px=corner_fill_px)


def corner_foot_px(
    width_f_px: float,
    width_g_px: float,
    angle_rad: float,
    *,
    corner_fill_px: float = 0.0,
    floor_rad: float = float(np.deg2rad(MIN_WIDTH_RULE_DEG)),
) -> float:
    """Distance from the crossing of the centrelines to the foot of one acute corner, px.

    ``(w_max + w_min cos(theta)) / (2 sin(theta)) + r cot(theta / 2)``: half of
    `crossing_gap_px` for a wedge of angle theta (its acute part, no less than ``floor_rad``).
    """
    theta = max(theta_acute(angle_rad), floor_rad)
    wide, narrow = max(width_f_px, width_g_px), min(width_f_px, width_g_px)
    foot = (wide + narrow * np.cos(theta)) / (2.0 * np.sin(theta))
    return float(foot + corner_fill_px / np.tan(theta / 2))


def theta_acute(angle_rad: float) -> float:
    """The acute part of the angle between two lines, rad in [0, pi/2]."""
    return float(np.arccos(min(abs(np.cos(angle_rad)), 1.0)))


def wedge_floor_rad(direction_px: float) -> float:
    """Smallest wedge angle the arms' tangents resolve: 2 atan(1 px / ``direction_px``).

    Each tangent is a chord over ``direction_px`` of skeleton whose ends lie to about a pixel.
    """
    return float(2.0 * np.arctan(1.0 / direction_px))


def fibre_widths_px(
    binary: np.ndarray, arms_px: list[np.ndarray], direction_px: float
) -> tuple[float, float]:
    """Widths of F (arms 1 and 3) and F' (arms 2 and 4) from the mask's distance transform, px.

    Along each arm, from ``direction_px`` past its branch point to ``direction_px`` short of its
    free end (clear of the crossing and of the tapering tip; the whole arm if it is shorter),
    the centreline's distance to the background is about half the width plus half a pixel.
    """
    rows = np.flatnonzero(binary.any(axis=1))
    cols = np.flatnonzero(binary.any(axis=0))
    lo = np.array([cols[0], rows[0]])
    crop = binary[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1]
    distance = background_distance_of(np.pad(crop, 1), (int(lo[0]) - 1, int(lo[1]) - 1))
    widths = []
    for path in arms_px:
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
        keep = (arc >= direction_px) & (arc <= arc[-1] - direction_px)
        inner = path[keep] if np.count_nonzero(keep) >= 3 else path
        u = np.clip(np.round(inner[:, 0]) - lo[0], 0, crop.shape[1] - 1) + lo[0]
        v = np.clip(np.round(inner[:, 1]) - lo[1], 0, crop.shape[0] - 1) + lo[1]
        widths.append(2.0 * float(np.median(distance.at(np.c_[u, v]))) - 1.0)
    return 0.5 * (widths[0] + widths[2]), 0.5 * (widths[1] + widths[3])


def _groups(points: np.ndarray, max_dist: float) -> list[list[int]]:
    """Single-linkage groups of points closer than ``max_dist`` (inclusive)."""
    n = len(points)
    label = list(range(n))
    for i in range(n):
        for j in range(i + 1, n):
            if np.linalg.norm(points[i] - points[j]) <= max_dist:
                old, new = label[j], label[i]
                label = [new if x == old else x for x in label]
    out: dict[int, list[int]] = {}
    for i, g in enumerate(label):
        out.setdefault(g, []).append(i)
    return list(out.values())


def _direction_point(path: np.ndarray, direction_px: float) -> np.ndarray:
    """The pixel ``direction_px`` along ``path`` (smoothed arc length), or its last pixel."""
    steps = np.linalg.norm(np.diff(path, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(steps)])
    scale = path_length_px(path) / arc[-1] if arc[-1] > 0 else 1.0
    k = int(np.searchsorted(arc * scale, direction_px))
    return path[min(k, len(path) - 1)]


def _angle(path: np.ndarray, centre: np.ndarray, direction_px: float) -> float:
    """Clockwise-on-screen polar angle in [0, 2*pi) of the branch's direction point."""
    du, dv = _direction_point(path, direction_px) - centre
    return float(np.arctan2(dv, du) % (2 * np.pi))


def _crossing_angle(arms: list[tuple[int, np.ndarray]], direction_px: float) -> float:
    """Angle between F (B1, B3) and F' (B2, B4) from the chords through the crossing.

    A fibre's direction is the chord from the point ``direction_px`` along one of its arms to
    the point ``direction_px`` along the other (clear of the bend the thinning leaves next to a
    branch point). For a fibre curved as a circular arc the chord is parallel to its tangent
    halfway, at the crossing, and a curl that varies is averaged over the span, where each
    arm's own direction further out has turned with the curl (shallow curled crossings: the
    chords within 2 degrees of the true angle where the arms' directions were 9-20 off).
    """
    points = [_direction_point(path, direction_px) for _, path in arms]
    f, g = points[0] - points[2], points[1] - points[3]
    return float(np.arctan2(abs(f[0] * g[1] - f[1] * g[0]), f @ g))


def _wedge_angles(
    arms: list[tuple[int, np.ndarray]], direction_px: float
) -> tuple[float, float] | None:
    """Angles of the two acute wedges of a crossing with two branch points, rad; else None.

    Only for two branch points holding two arms each, one of F and one of F' (neighbours in
    the clockwise order): there each branch point ends the dark wedge between its two arms. A
    wedge's angle is that between its arms' own tangents, the chords from ``direction_px`` to
    ``2 direction_px`` along each (clear of the bend the thinning leaves at the branch point),
    taken as rays out of the crossing. None also when a wedge is not acute (an H: the two arms
    at a branch point continue one fibre) -- then no corner of a crossing ends there.
    """
    nodes = [node for node, _ in arms]
    if len(set(nodes)) != 2:
        return None
    angles = []
    for node in sorted(set(nodes)):
        mine = [i for i, n in enumerate(nodes) if n == node]
        if len(mine) != 2 or (mine[1] - mine[0]) % 2 == 0:
            return None
        rays = []
        for i in mine:
            path = arms[i][1]
            rays.append(
                _direction_point(path, 2 * direction_px) - _direction_point(path, direction_px)
            )
        a, b = rays
        angle = float(np.arctan2(abs(a[0] * b[1] - a[1] * b[0]), a @ b))
        if not angle < np.pi / 2:
            return None
        angles.append(angle)
    return angles[0], angles[1]


class _Links:
    """Shortest paths between branch points along the crossing's internal edges."""

    def __init__(self, graph: SkeletonGraph, internal: list[int]) -> None:
        self.graph = graph
        self.adj: dict[int, list[tuple[int, int]]] = {}
        for e in internal:
            a, b = (int(x) for x in graph.edges[e])
            if a != b:
                self.adj.setdefault(a, []).append((b, e))
                self.adj.setdefault(b, []).append((a, e))

    def path(self, start: int, goal: int) -> np.ndarray:
        """Pixels from ``start`` to ``goal`` (Dijkstra on path lengths), (K, 2)."""
        if start == goal:
            return self.graph.nodes_px[[start]].copy()
        best = {start: 0.0}
        back: dict[int, tuple[int, int]] = {}
        heap = [(0.0, start)]
        while heap:
            d, node = heapq.heappop(heap)
            if node == goal:
                break
            if d > best[node]:
                continue
            for nxt, e in self.adj.get(node, []):
                nd = d + float(self.graph.lengths_px[e])
                if nd < best.get(nxt, np.inf):
                    best[nxt] = nd
                    back[nxt] = (node, e)
                    heapq.heappush(heap, (nd, nxt))
        pieces: list[np.ndarray] = []
        node = goal
        while node != start:
            prev, e = back[node]
            p = self.graph.paths_px[e]
            pieces.append(p if int(self.graph.edges[e, 1]) == node else p[::-1])
            node = prev
        return _concat(pieces[::-1])


def _join(
    arm_a: tuple[int, np.ndarray], arm_b: tuple[int, np.ndarray], links: _Links
) -> np.ndarray:
    """One fibre from arm A's free end through the crossing to arm B's free end."""
    (node_a, path_a), (node_b, path_b) = arm_a, arm_b
    middle = links.path(node_a, node_b) if node_a != node_b else path_a[:1]
    return _concat([path_a[::-1], middle, path_b])


def _concat(pieces: list[np.ndarray]) -> np.ndarray:
    """Concatenate pixel paths, dropping a pixel repeated where one ends and the next starts."""
    out: list[np.ndarray] = []
    for p in pieces:
        if out and len(p) and np.array_equal(out[-1][-1], p[0]):
            p = p[1:]
        if out and len(p):
            # Entry and exit pixels of a branch-point cluster may differ: bridge the gap.
            a, b = out[-1][-1], p[0]
            n = int(np.max(np.abs(b - a)))
            if n > 1:
                out.append(np.round(a + (b - a) * (np.arange(1, n)[:, None] / n)))
        if len(p):
            out.append(p)
    return np.concatenate(out).astype(np.float64) if out else np.zeros((0, 2))
