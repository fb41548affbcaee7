"""Grasp point search of Section III.D: the best combination satisfying Conditions 1-5.

The search is exact over the vertices of the resampled fibres. Candidate pairs of primary
points (one from each side of the bond) are visited in blocks in order of their summed distance
to the bond point, and for each pair the nearest admissible secondary point comes from a
range-minimum query over the secondaries sorted by section direction, since Condition 5 admits
exactly the secondaries whose direction lies within γ of the perpendicular to the primary line.
The visit stops when no remaining pair, even with the nearest secondary, can beat the best.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from grasp.conditions import FiberCandidates, Uncertainty, fiber_candidates, plan_margins
from grasp.geometry import line_angle_between_rad
from grasp.params import GraspParams
from recon.reasons import Reason

DEFAULT_SPACING_UM = 1.0
_PAIRS_PER_BLOCK = 200_000
_SEED = 48


@dataclass(frozen=True)
class GraspChoice:
    """The combination chosen by the search, in the fibres' frame."""

    primary_fiber: Literal["A", "B"]
    primary_um: np.ndarray  # (2, 3) the primaries, before then after the bond along the fibre
    secondary_um: np.ndarray  # (3,) the secondary point on the other fibre
    chord_rad: np.ndarray  # (3,) xy directions of the three grasp sections, [0, π)
    summed_distance_um: float  # Condition 1: sum of the three distances to the bond point


@dataclass(frozen=True)
class SearchOutcome:
    """The search's answer: a choice, or the reason there is none."""

    choice: GraspChoice | None
    reason: Reason | None


def search_grasp(
    fiber_a_um: np.ndarray,
    fiber_b_um: np.ndarray,
    bond_point_um: np.ndarray,
    params: GraspParams,
    *,
    spacing_um: float = DEFAULT_SPACING_UM,
    uncertainty: Uncertainty | None = None,
) -> SearchOutcome:
    """Find the grasp with the smallest summed distance to the bond point (Conditions 1-5).

    Both ways round are tried (A primary with B secondary, then B with A); the best of the two
    wins, A on a tie. Conditions 2-5 are tightened by the margin of ``params``
    (`grasp.conditions.plan_margins`, from the reconstruction's ``uncertainty``); among the
    combinations that hold under the tightened conditions the smallest summed distance wins.

    Parameters
    ----------
    fiber_a_um, fiber_b_um : (N, 3), (M, 3) the fibres end to end, µm.
    bond_point_um : (3,) the bond point M_b.
    params : Table I thresholds.
    spacing_um : the fibres are resampled at most this far apart; grasp points are vertices.
    uncertainty : the reconstruction's per-vertex uncertainty, for ``margin = "auto"``.

    Returns
    -------
    SearchOutcome with reason ``no-primary-points`` when no fibre has primary candidates on
    both sides of the bond, ``no-secondary-point`` when no such fibre's partner has secondary
    candidates, ``no-straight-combination`` when no combination satisfies Condition 5.
    """
    return _search(
        fiber_a_um, fiber_b_um, bond_point_um, params, spacing_um, _best_pruned,
        _least_sampled, uncertainty,
    )  # fmt: skip


def search_grasp_brute_force(
    fiber_a_um: np.ndarray,
    fiber_b_um: np.ndarray,
    bond_point_um: np.ndarray,
    params: GraspParams,
    *,
    spacing_um: float = DEFAULT_SPACING_UM,
) -> SearchOutcome:
    """Same as `search_grasp`, by testing every triple: the reference for tests and benchmarks.

    Cost grows as the cube of the number of vertices: use it on coarsely resampled fibres.
    """
    return _search(
        fiber_a_um, fiber_b_um, bond_point_um, params, spacing_um, _best_brute_force,
        _least_brute_force,
    )  # fmt: skip


def _search(
    fiber_a_um, fiber_b_um, bond_point_um, params, spacing_um, best_in, least_in, uncertainty=None
) -> SearchOutcome:
    bond = np.asarray(bond_point_um, dtype=np.float64)
    a = np.asarray(fiber_a_um, dtype=np.float64)
    b = np.asarray(fiber_b_um, dtype=np.float64)
    margin_a, margin_b = plan_margins(params, uncertainty)
    cand_a = fiber_candidates(a, b, bond, params, spacing_um=spacing_um, margin=margin_a)
    cand_b = fiber_candidates(b, a, bond, params, spacing_um=spacing_um, margin=margin_b)
    both: list[tuple[Literal["A", "B"], FiberCandidates, FiberCandidates]] = [
        ("A", cand_a, cand_b),
        ("B", cand_b, cand_a),
    ]
    ways = [
        way
        for way in both
        if np.any(way[1].primary & (way[1].side < 0)) and np.any(way[1].primary & (way[1].side > 0))
    ]
    if not ways:
        return SearchOutcome(None, "no-primary-points")
    ways = [w for w in ways if np.any(w[2].secondary)]
    if not ways:
        return SearchOutcome(None, "no-secondary-point")
    gamma_rad = np.deg2rad(max(params.gamma_deg - margin_a.angle_deg, 0.0))
    jaw_rad = np.deg2rad(max(params.jaw_tolerance_deg - margin_a.angle_deg, 0.0))
    kind = params.turn
    if kind == "eq9" and params.objective == "distance":
        # Eq. (9) turns the primaries' line onto the jaws: then β is the angle to the jaws.
        gamma_rad, jaw_rad = min(gamma_rad, jaw_rad), np.inf
    bound_rad = jaw_rad
    if params.objective == "alignment":
        least = min((least_in(prim, sec, gamma_rad, kind) for _, prim, sec in ways), default=np.inf)
        if least <= jaw_rad:
            # Plans within the resolution of the best alignment count as aligned as well.
            bound_rad = min(least + np.deg2rad(params.align_resolution_deg), jaw_rad)
    best_total = np.inf
    choice = None
    for name, prim, sec in ways:
        found = best_in(prim, sec, gamma_rad, _Bound(kind, bound_rad), best_total)
        if found is not None:
            best_total, i, j, k = found
            choice = GraspChoice(
                primary_fiber=name,
                primary_um=prim.points_um[[i, j]],
                secondary_um=sec.points_um[k],
                chord_rad=np.array([prim.chord_rad[i], prim.chord_rad[j], sec.chord_rad[k]]),
                summed_distance_um=float(best_total),
            )
    if choice is None:
        return SearchOutcome(None, "no-straight-combination")
    return SearchOutcome(choice, None)


@dataclass(frozen=True)
class _Bound:
    """The bound on the sections' angles to their jaws after a turn (`GraspParams.turn`).

    ``kind`` "eq9": the largest signed β; "aligned": half the spread of the three signed β's
    (each section against the primaries' line, the secondary's against its perpendicular),
    the largest angle the aligned turn leaves; "least-squares": their standard deviation, the
    root mean square angle the least-squares turn leaves. ``rad`` is the bound (inf: none).
    """

    kind: str
    rad: float

    def interval(self, b1: np.ndarray, b2: np.ndarray, gamma_rad: float):
        """For pairs with primary β's ``b1``, ``b2`` (within γ): which pairs can meet the bound
        with some secondary, and the interval [lo, hi] of the secondary's signed β that does."""
        lo = np.full(np.shape(b1), -gamma_rad)
        hi = np.full(np.shape(b1), gamma_rad)
        if not np.isfinite(self.rad):
            return np.ones(np.shape(b1), dtype=bool), lo, hi
        if self.kind == "eq9":
            ok = (np.abs(b1) <= self.rad) & (np.abs(b2) <= self.rad)
            return ok, np.maximum(lo, -self.rad), np.minimum(hi, self.rad)
        if self.kind == "aligned":
            ok = np.abs(b1 - b2) <= 2 * self.rad
            lo = np.maximum(lo, np.maximum(b1, b2) - 2 * self.rad)
            hi = np.minimum(hi, np.minimum(b1, b2) + 2 * self.rad)
            return ok, lo, hi
        # Three values' variance is u²/6 + 2v²/9, u = b1 - b2, v the secondary's β less the
        # primaries' mean c: within the bound R for |v| <= sqrt(4.5 R² - 0.75 u²).
        u2 = (b1 - b2) ** 2
        room = 4.5 * self.rad**2 - 0.75 * u2
        ok = room >= 0.0
        w = np.sqrt(np.maximum(room, 0.0))
        c = (b1 + b2) / 2
        return ok, np.maximum(lo, c - w), np.minimum(hi, c + w)


def _misalign_rad(kind: str, signed: np.ndarray) -> np.ndarray:
    """The measure `_Bound` bounds, of signed β's stacked along the first axis, (...)."""
    if kind == "eq9":
        return np.abs(signed).max(axis=0)
    if kind == "aligned":
        return (signed.max(axis=0) - signed.min(axis=0)) / 2
    return signed.std(axis=0)


def _sides(prim: FiberCandidates, sec: FiberCandidates):
    """Indices of the two primary sides and the secondaries, each sorted by distance to M_b."""
    out = []
    for mask in (
        prim.primary & (prim.side < 0) & ~np.isnan(prim.chord_rad),
        prim.primary & (prim.side > 0) & ~np.isnan(prim.chord_rad),
    ):
        idx = np.flatnonzero(mask)
        out.append(idx[np.argsort(prim.bond_distance_um[idx], kind="stable")])
    idx = np.flatnonzero(sec.secondary & ~np.isnan(sec.chord_rad))
    out.append(idx[np.argsort(sec.bond_distance_um[idx], kind="stable")])
    return out


def _signed_rad(angle_rad: np.ndarray) -> np.ndarray:
    """An angle between undirected lines with its sign, in [-π/2, π/2)."""
    return np.mod(angle_rad + np.pi / 2, np.pi) - np.pi / 2


def _best_pruned(
    prim: FiberCandidates, sec: FiberCandidates, gamma_rad: float, jaw: _Bound, bound: float
):
    """Best (total, i, j, k) of one way round beating ``bound``, or None; exact, pruned.

    Condition 5 with ``gamma_rad``; the three signed β's must also meet ``jaw``
    (`GraspParams.jaw_tolerance_deg` after the plan's turn), which leaves each pair of
    primaries an interval of secondary directions still (`_Bound.interval`).
    """
    idx1, idx2, idxs = _sides(prim, sec)
    if len(idxs) == 0:
        return None
    nearest = _SecondaryQuery(sec.chord_rad[idxs], sec.bond_distance_um[idxs], gamma_rad)
    # A primary whose section is not within 2γ of perpendicular to some secondary's cannot
    # be within γ of a line that the secondary is within γ of perpendicular to.
    idx1 = idx1[nearest.reachable(prim.chord_rad[idx1])]
    idx2 = idx2[nearest.reachable(prim.chord_rad[idx2])]
    if len(idx1) == 0 or len(idx2) == 0:
        return None
    d1 = prim.bond_distance_um[idx1]
    d2 = prim.bond_distance_um[idx2]
    xy1 = prim.points_um[idx1, :2]
    xy2 = prim.points_um[idx2, :2]
    c1 = prim.chord_rad[idx1]
    c2 = prim.chord_rad[idx2]
    ds_min = float(sec.bond_distance_um[idxs[0]])
    best = bound
    found = None

    def block(rows: slice, jmax: int) -> None:
        """Try pairs (rows, :jmax), keeping the best that beats ``best``."""
        nonlocal best, found
        pair_sum = d1[rows, None] + d2[None, :jmax]
        ii, jj = np.nonzero(pair_sum + ds_min < best)
        ii += rows.start
        theta = np.mod(np.arctan2(xy2[jj, 1] - xy1[ii, 1], xy2[jj, 0] - xy1[ii, 0]), np.pi)
        # The second primary's angle only where the first one's is within γ (most are not).
        b1 = _signed_rad(c1[ii] - theta)
        ok = np.abs(b1) <= gamma_rad
        ii, jj, theta, b1 = ii[ok], jj[ok], theta[ok], b1[ok]
        b2 = _signed_rad(c2[jj] - theta)
        ok = np.abs(b2) <= gamma_rad
        ii, jj, theta, b1, b2 = ii[ok], jj[ok], theta[ok], b1[ok], b2[ok]
        fits, lo, hi = jaw.interval(b1, b2, gamma_rad)
        fits &= lo <= hi
        ii, jj, theta, lo, hi = ii[fits], jj[fits], theta[fits], lo[fits], hi[fits]
        if len(ii) == 0:
            return
        ds, ks = nearest(theta, lo, hi)
        total = d1[ii] + d2[jj] + ds
        m = int(np.argmin(total))
        if total[m] < best:
            best = float(total[m])
            found = (best, idx1[ii[m]], idx2[jj[m]], idxs[ks[m]])

    # A small block of the nearest pairs first, so that the bound prunes from the start.
    block(slice(0, min(len(d1), _SEED)), min(len(d2), _SEED))
    start = 0
    while start < len(d1) and d1[start] + d2[0] + ds_min < best:
        # Pairs with d1 + d2 + ds_min >= best cannot win, whatever their secondary.
        jmax = int(np.searchsorted(d2, best - ds_min - d1[start], side="left"))
        stop = min(len(d1), start + max(1, _PAIRS_PER_BLOCK // max(jmax, 1)))
        block(slice(start, stop), jmax)
        start = stop
    return found


class _SecondaryQuery:
    """Nearest secondary whose section is within γ of perpendicular to a line, in O(1) a query.

    Secondaries are sorted by section direction and repeated shifted by π, so the admissible
    directions of any line form one contiguous index range; a sparse table answers the
    range minimum of distance to the bond point.
    """

    def __init__(self, chord_rad: np.ndarray, distance_um: np.ndarray, gamma_rad: float) -> None:
        order = np.argsort(chord_rad, kind="stable")
        self._n = len(order)
        self._angle = np.concatenate([chord_rad[order], chord_rad[order] + np.pi])
        self._gamma = gamma_rad
        value = np.concatenate([distance_um[order], distance_um[order]])
        arg = np.concatenate([order, order])
        levels_v = [value]
        levels_a = [arg]
        width = 1
        while 2 * width <= len(value):
            v, a = levels_v[-1], levels_a[-1]
            pick = v[width:] < v[:-width]
            levels_v.append(np.where(pick, v[width:], v[:-width]))
            levels_a.append(np.where(pick, a[width:], a[:-width]))
            width *= 2
        size = len(value)
        self._value = np.full((len(levels_v), size), np.inf)
        self._arg = np.zeros((len(levels_v), size), dtype=np.int64)
        for k, (v, a) in enumerate(zip(levels_v, levels_a, strict=True)):
            self._value[k, : len(v)] = v
            self._arg[k, : len(a)] = a

    def reachable(self, chord_rad: np.ndarray) -> np.ndarray:
        """Whether some secondary's section is within 2γ of perpendicular to each chord."""
        half = 2 * self._gamma + 1e-9  # the slack keeps boundary cases, never drops one
        if half >= np.pi / 2:
            return np.ones(len(chord_rad), dtype=bool)
        lo = np.mod(chord_rad + np.pi / 2 - half, np.pi)
        left = np.searchsorted(self._angle, lo, side="left")
        right = np.searchsorted(self._angle, lo + 2 * half, side="right")
        return right > left

    def __call__(
        self, line_rad: np.ndarray, lo_rad: np.ndarray, hi_rad: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Return (distance, index into the secondaries) for each line; inf where none fits.

        A secondary fits a line when its section's signed angle to the line's perpendicular
        lies in [``lo_rad``, ``hi_rad``] (within [-γ, γ]).
        """
        lo = np.mod(line_rad + np.pi / 2 + lo_rad, np.pi)
        hi = lo + (hi_rad - lo_rad)
        left = np.searchsorted(self._angle, lo, side="left")
        right = np.minimum(np.searchsorted(self._angle, hi, side="right"), left + self._n)
        length = right - left
        has = length > 0
        k = np.zeros_like(length)
        k[has] = np.floor(np.log2(length[has])).astype(length.dtype)
        first = np.where(has, left, 0)
        second = np.where(has, right - (1 << k), 0)
        v1 = self._value[k, first]
        v2 = self._value[k, second]
        pick = v2 < v1
        value = np.where(has, np.where(pick, v2, v1), np.inf)
        arg = np.where(pick, self._arg[k, second], self._arg[k, first])
        return value, arg


def _best_brute_force(
    prim: FiberCandidates, sec: FiberCandidates, gamma_rad: float, jaw: _Bound, bound: float
):
    """Best (total, i, j, k) of one way round beating ``bound``, or None; every triple tried."""
    idx1, idx2, idxs = _sides(prim, sec)
    best = bound
    found = None
    for i in idx1:
        p1 = prim.points_um[i]
        p2 = prim.points_um[idx2]
        theta = np.mod(np.arctan2(p2[:, 1] - p1[1], p2[:, 0] - p1[0]), np.pi)  # (n2,)
        beta_1 = line_angle_between_rad(prim.chord_rad[i], theta)
        beta_2 = line_angle_between_rad(prim.chord_rad[idx2], theta)
        beta_s = np.pi / 2 - line_angle_between_rad(sec.chord_rad[idxs][None, :], theta[:, None])
        ok = (beta_1 <= gamma_rad)[:, None] & (beta_2 <= gamma_rad)[:, None] & (beta_s <= gamma_rad)
        if np.isfinite(jaw.rad):
            signed = _signed_triples(prim, sec, i, idx2, idxs, theta)
            ok &= _misalign_rad(jaw.kind, signed) <= jaw.rad
        total = (
            prim.bond_distance_um[i]
            + prim.bond_distance_um[idx2][:, None]
            + sec.bond_distance_um[idxs][None, :]
        )
        total = np.where(ok, total, np.inf)
        if total.size and total.min() < best:
            jj, kk = np.unravel_index(int(np.argmin(total)), total.shape)
            best = float(total[jj, kk])
            found = (best, i, idx2[jj], idxs[kk])
    return found


def _signed_triples(prim, sec, i, idx2, idxs, theta):
    """The signed β's (3, n2, ns) of primary ``i`` with each of ``idx2`` and each secondary."""
    return np.stack(
        np.broadcast_arrays(
            _signed_rad(prim.chord_rad[i] - theta)[:, None],
            _signed_rad(prim.chord_rad[idx2] - theta)[:, None],
            _signed_rad(sec.chord_rad[idxs][None, :] - theta[:, None] - np.pi / 2),
        )
    )


def _least_brute_force(
    prim: FiberCandidates, sec: FiberCandidates, gamma_rad: float, kind: str
) -> float:
    """The least `_misalign_rad` of one way round under Condition 5 (inf if none); every triple."""
    idx1, idx2, idxs = _sides(prim, sec)
    least = np.inf
    for i in idx1:
        p1 = prim.points_um[i]
        p2 = prim.points_um[idx2]
        theta = np.mod(np.arctan2(p2[:, 1] - p1[1], p2[:, 0] - p1[0]), np.pi)
        signed = _signed_triples(prim, sec, i, idx2, idxs, theta)
        ok = np.all(np.abs(signed) <= gamma_rad, axis=0)
        if ok.any():
            least = min(least, float(_misalign_rad(kind, signed)[ok].min()))
    return least


_LEAST_PER_SIDE = 256


def _least_sampled(
    prim: FiberCandidates, sec: FiberCandidates, gamma_rad: float, kind: str
) -> float:
    """The least `_misalign_rad` of one way round under Condition 5 (inf if none), fast.

    For a pair of primaries the best secondary is the one whose signed β lies nearest the
    pair's own best value (0 for "eq9", the primaries' interval for "aligned", their mean for
    "least-squares"): one of the two secondaries on either side of it in direction, found by
    bisection. Every secondary is tried that way, but of each primary side only every k-th
    candidate, k the least that leaves at most 256 (all of them on the coarse fibres of tests):
    the answer is then the exact least or a little above it, never below, so a plan within it
    plus `GraspParams.align_resolution_deg` always exists.
    """
    idx1, idx2, idxs = _sides(prim, sec)
    if len(idx1) == 0 or len(idx2) == 0 or len(idxs) == 0:
        return np.inf
    idx1 = idx1[:: -(-len(idx1) // _LEAST_PER_SIDE)]
    idx2 = idx2[:: -(-len(idx2) // _LEAST_PER_SIDE)]
    order = np.argsort(sec.chord_rad[idxs], kind="stable")
    a = sec.chord_rad[idxs][order]
    line = np.concatenate([a - np.pi, a, a + np.pi])  # directions unwrapped over three turns
    xy1, xy2 = prim.points_um[idx1, :2], prim.points_um[idx2, :2]
    theta = np.mod(
        np.arctan2(xy2[None, :, 1] - xy1[:, None, 1], xy2[None, :, 0] - xy1[:, None, 0]), np.pi
    ).ravel()
    b1 = _signed_rad(np.repeat(prim.chord_rad[idx1], len(idx2)) - theta)
    b2 = _signed_rad(np.tile(prim.chord_rad[idx2], len(idx1)) - theta)
    ok = (np.abs(b1) <= gamma_rad) & (np.abs(b2) <= gamma_rad)
    theta, b1, b2 = theta[ok], b1[ok], b2[ok]
    if len(theta) == 0:
        return np.inf
    if kind == "eq9":
        target = np.zeros_like(b1)
    elif kind == "aligned":
        target = np.minimum(b1, b2)  # the nearest to the interval [min, max] is on one side
    else:
        target = (b1 + b2) / 2
    direction = np.mod(theta + np.pi / 2 + target, np.pi)
    right = np.searchsorted(line, direction, side="left")  # within [n, 2n]: a turn either side
    best = np.full(len(theta), np.inf)
    for at in (right, right - 1):
        bs = target + (line[at] - direction)
        signed = np.stack([b1, b2, bs])
        value = np.where(np.abs(bs) <= gamma_rad, _misalign_rad(kind, signed), np.inf)
        best = np.minimum(best, value)
    return float(best.min())
