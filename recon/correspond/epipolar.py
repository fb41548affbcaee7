"""The epipolar matcher (default): each C1 point where its epipolar line crosses the C2 fibre.

Both fibres are smoothed and resampled at one pixel of arc length. Where the fibre runs along
the epipolar lines the crossings are unreliable, and the matcher falls back (``fallback``) to
the curvature pairing, or (default, more accurate) to a height profile fitted to the crossings
it has. With the curvature pairing alone the equal sections between extremes err by pixels
along the fibre: where that is along the epipolar lines, every pixel is about 10-14 µm of
height, which is why this matcher is the default.

Only crossings within ``max_jump`` samples of the first guess can win, so they are looked for
in that band of the C2 fibre (`epipolar_crossings`), not among all n1 x n2 line-segment pairs
(`epipolar_crossings_dense`, the reference it is tested against).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial import KDTree

from recon.camera import project, rays_at_height, triangulate
from recon.centreline import SKELETON_PX
from recon.correspond.chain import monotone_index
from recon.correspond.config import FiberCorrespondence
from recon.correspond.curvature import curvature_anchors, from_anchors
from recon.params import CorrespondConfig
from recon.polyline import (
    arc_length_um,
    local_linear_support,
    local_quadratic_support,
    point_at,
    smooth_resample,
)

PRECISE_PX = 0.05
"""1-sigma (px) of a centreline sample that weighs fully (`recon.centreline.SIGMA_FLOOR_PX`)."""

# (c1, c2, F, guess_j, *, max_jump) -> (j, sin_angle), as `epipolar_crossings`.
Crossings = Callable[..., tuple[np.ndarray, np.ndarray]]


def fundamental_matrix(P1: np.ndarray, P2: np.ndarray) -> np.ndarray:
    """Fundamental matrix F with m2^T F m1 = 0, from two camera matrices (F = [e2]x P2 P1^+)."""
    _, _, vt = np.linalg.svd(P1)
    centre1 = vt[-1]
    e2 = P2 @ centre1
    ex = np.array([[0, -e2[2], e2[1]], [e2[2], 0, -e2[0]], [-e2[1], e2[0], 0]])
    F = ex @ P2 @ np.linalg.pinv(P1)
    return F / np.linalg.norm(F)


def epipolar_crossings(
    c1: np.ndarray,
    c2: np.ndarray,
    F: np.ndarray,
    guess_j: np.ndarray,
    *,
    max_jump: float,
) -> tuple[np.ndarray, np.ndarray]:
    """For each C1 sample, where its epipolar line crosses the C2 polyline (sub-pixel).

    Of several crossings the one nearest ``guess_j`` (a fractional C2 index) wins, if within
    ``max_jump`` samples (ties: the lower index). A crossing at ``j + t`` (0 <= t <= 1) on
    segment j is within reach only if ``guess - max_jump - 1 <= j <= guess + max_jump``, so
    only that band of segments is looked at: O(n1 max_jump) instead of O(n1 n2).

    Returns
    -------
    j : (n1,) fractional C2 sample index, NaN where no crossing.
    sin_angle : (n1,) sine of the angle between fibre and line there (0 where no crossing).
    """
    lines = _epipolar_lines(c1, F)
    n1, n2 = len(c1), len(c2)
    # One more segment on each side than needed, so rounding cannot lose a candidate.
    lo = np.clip(np.floor(guess_j - max_jump).astype(np.int64) - 2, 0, n2 - 2)
    hi = np.clip(np.ceil(guess_j + max_jump).astype(np.int64) + 1, 0, n2 - 2)
    width = int(np.max(hi - lo)) + 1 if n1 else 1
    seg = lo[:, None] + np.arange(width)[None, :]  # (n1, width) segment indices
    inside = seg <= hi[:, None]
    vert = np.minimum(np.c_[seg, seg[:, -1:] + 1], n2 - 1)  # (n1, width + 1) vertices
    d = lines[:, :1] * c2[vert, 0] + lines[:, 1:2] * c2[vert, 1] + lines[:, 2:3]
    d0, d1 = d[:, :-1], d[:, 1:]
    cross = inside & (d0 * d1 <= 0) & (d0 != d1)
    with np.errstate(divide="ignore", invalid="ignore"):
        jf = seg + d0 / (d0 - d1)
    gap = np.where(cross, np.abs(jf - guess_j[:, None]), np.inf)
    best = np.argmin(gap, axis=1)  # the first (lowest index) of equal gaps, as the reference
    rows = np.arange(n1)
    ok = gap[rows, best] <= max_jump
    j = np.where(ok, jf[rows, best], np.nan)
    return j, _sin_angle(j, c2, lines)


def epipolar_crossings_dense(
    c1: np.ndarray,
    c2: np.ndarray,
    F: np.ndarray,
    guess_j: np.ndarray,
    *,
    max_jump: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Reference for `epipolar_crossings`: every line against every segment, (n1, n2) at once."""
    lines = _epipolar_lines(c1, F)
    d = lines[:, :2] @ c2.T + lines[:, 2:3]  # (n1, n2) signed distances, px
    cross = (d[:, :-1] * d[:, 1:] <= 0) & (d[:, :-1] != d[:, 1:])
    rows, cols = np.nonzero(cross)
    t = d[rows, cols] / (d[rows, cols] - d[rows, cols + 1])
    jf = cols + t
    gap = np.abs(jf - guess_j[rows])
    j = np.full(len(c1), np.nan)
    if rows.size:
        order = np.lexsort((gap, rows))
        first = np.r_[True, rows[order][1:] != rows[order][:-1]]
        pick = order[first]
        ok = gap[pick] <= max_jump
        j[rows[pick][ok]] = jf[pick][ok]
    return j, _sin_angle(j, c2, lines)


def _epipolar_lines(c1: np.ndarray, F: np.ndarray) -> np.ndarray:
    """(n1, 3) epipolar lines a u + b v + c = 0 in C2 of the C1 points, with a^2 + b^2 = 1."""
    lines = np.c_[c1, np.ones(len(c1))] @ F.T
    return lines / np.hypot(lines[:, 0], lines[:, 1])[:, None]


def _sin_angle(j: np.ndarray, c2: np.ndarray, lines: np.ndarray) -> np.ndarray:
    """(n1,) sine of the angle between the C2 fibre at ``j`` and the line (0 where j is NaN)."""
    sin_angle = np.zeros(len(j))
    has = ~np.isnan(j)
    seg = np.minimum(np.floor(j[has]).astype(np.int64), len(c2) - 2)
    tangent = c2[seg + 1] - c2[seg]
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-12)
    sin_angle[has] = np.abs(np.einsum("ij,ij->i", tangent, lines[has, :2]))
    return sin_angle


@dataclass(frozen=True)
class _Crossings:
    """One fibre's resampled skeletons and its reliable epipolar crossings."""

    c1: np.ndarray  # (n1, 2) smoothed C1 fibre, 1 px apart
    c2: np.ndarray  # (n2, 2) smoothed C2 fibre
    epi: np.ndarray  # (E, 2) monotone reliable crossings (C1 index, fractional C2 index)
    sin_angle: np.ndarray  # (E,) sine of the crossing angle of each
    points_um: np.ndarray  # (E, 3) the crossings triangulated
    precision: np.ndarray  # (E,) 0-1, weight of each crossing for its centrelines' uncertainty
    sigma1: np.ndarray | None  # (n1,) 1-sigma (px) of each c1 sample, None if unknown
    sigma2: np.ndarray | None  # (n2,) the same of c2


def match_fibers(
    fibers1_px: tuple[np.ndarray, ...],
    fibers2_px: tuple[np.ndarray, ...],
    P1: np.ndarray,
    P2: np.ndarray,
    config: CorrespondConfig,
    *,
    pixel_size_um: float,
    t_c_px: np.ndarray,
    crossings: Crossings | None = None,
    sigma1_px: tuple[np.ndarray, ...] | None = None,
    sigma2_px: tuple[np.ndarray, ...] | None = None,
) -> tuple[FiberCorrespondence | None, ...]:
    """Pair the points of each fibre by epipolar crossings; see `recon.correspond.match_fibers`.

    ``sigma1_px``, ``sigma2_px`` (per fibre, (K,) along its given polyline) are the centrelines'
    1-sigma uncertainties (`recon.centreline`): a crossing then weighs in the plane and height
    fits by ``min(1, 2 PRECISE_PX^2 / (sigma1^2 + sigma2^2))`` besides its angle, so bridged
    stretches of a centreline count for little where measured ones are near.

    The fibres of one bond share the sample plane, so the "depth" fallback fits that plane
    to the reliable crossings of all of them: a fibre running along the epipolar lines then
    still gets the plane's tilt. ``crossings`` finds them (default `epipolar_crossings`;
    `epipolar_crossings_dense` is its reference).
    """
    F = fundamental_matrix(P1, P2)
    prepared = [
        _prepare(
            np.asarray(f1, float),
            np.asarray(f2, float),
            P1,
            P2,
            F,
            config,
            pixel_size_um=pixel_size_um,
            t_c_px=t_c_px,
            crossings=crossings or epipolar_crossings,
            sigmas=(
                None if sigma1_px is None or sigma2_px is None else (sigma1_px[k], sigma2_px[k])
            ),
        )
        for k, (f1, f2) in enumerate(zip(fibers1_px, fibers2_px, strict=True))
    ]
    plane = None
    if config.fallback == "depth":
        usable = [p for p in prepared if p is not None and len(p.epi)]
        if usable:
            plane = _fit_plane(
                np.concatenate([p.points_um for p in usable]),
                np.concatenate([p.sin_angle**2 * p.precision for p in usable]),
                config.depth_max_dev_um,
            )
    return tuple(
        None if p is None else _pairs(p, P1, P2, config, plane, pixel_size_um=pixel_size_um)
        for p in prepared
    )


def _prepare(
    fiber1_px: np.ndarray,
    fiber2_px: np.ndarray,
    P1: np.ndarray,
    P2: np.ndarray,
    F: np.ndarray,
    config: CorrespondConfig,
    *,
    pixel_size_um: float,
    t_c_px: np.ndarray,
    crossings: Crossings,
    sigmas: tuple[np.ndarray, np.ndarray] | None,
) -> _Crossings | None:
    c1 = smooth_resample(fiber1_px, config.smooth_2d_px)
    c2 = smooth_resample(fiber2_px, config.smooth_2d_px)
    if min(len(c1), len(c2)) < 3:
        return None
    _, guess = KDTree(c2).query(c1 - np.asarray(t_c_px, float).reshape(2))
    window = max(round(config.window_um / pixel_size_um), 3)
    j, sin_angle = crossings(c1, c2, F, np.asarray(guess, float), max_jump=2.0 * window)
    good = np.nonzero(sin_angle >= np.sin(np.deg2rad(config.epipolar_min_angle_deg)))[0]
    good = good[monotone_index(np.c_[good, j[good]])]
    epi = np.c_[good, j[good]]
    points = triangulate(P1, P2, c1[good], point_at(c2, j[good])) if len(good) else np.zeros((0, 3))
    precision = np.ones(len(good))
    sigma1 = sigma2 = None
    if sigmas is not None:
        sigma1, sigma2 = _along(sigmas[0], len(c1)), _along(sigmas[1], len(c2))
        s1 = sigma1[good]
        s2 = np.interp(j[good], np.arange(len(c2)), sigma2)
        precision = np.minimum(1.0, 2 * PRECISE_PX**2 / np.maximum(s1**2 + s2**2, 1e-12))
    return _Crossings(c1, c2, epi, sin_angle[good], points, precision, sigma1, sigma2)


def _along(values: np.ndarray, n: int) -> np.ndarray:
    """``values`` given along a polyline, taken at ``n`` even steps of its length (by index)."""
    values = np.asarray(values, dtype=np.float64)
    return np.interp(np.linspace(0, len(values) - 1, n), np.arange(len(values)), values)


def _pairs(
    p: _Crossings,
    P1: np.ndarray,
    P2: np.ndarray,
    config: CorrespondConfig,
    plane: np.ndarray | None,
    *,
    pixel_size_um: float,
) -> FiberCorrespondence | None:
    if config.fallback == "depth" and plane is not None:
        if len(p.c1) < config.min_pairs:
            return None
        m2 = _depth_fill(
            p,
            P1,
            P2,
            plane,
            sigma_px=config.depth_sigma_um / pixel_size_um,
            min_support=config.depth_min_support,
            max_dev_um=config.depth_max_dev_um,
        )
        disparity = None
        if p.sigma1 is not None and p.sigma2 is not None:
            # Each C2 partner lies on (or within a fraction of a pixel of) the C2 centreline:
            # its sigma is that of the nearest C2 sample.
            # No sample is less certain than the skeleton pixel it refines.
            _, near = KDTree(p.c2).query(m2)
            disparity = np.hypot(
                np.minimum(p.sigma1, SKELETON_PX), np.minimum(p.sigma2[near], SKELETON_PX)
            )
        return FiberCorrespondence(
            p.c1, m2, arc_length_um(p.c1), p.epi, len(p.epi) / len(p.c1), disparity
        )
    # The curvature anchors fill the stretches the epipolar lines cannot resolve (also for
    # the "depth" fallback when no fibre of the bond has a reliable crossing to fit a plane).
    curv = curvature_anchors(p.c1, p.c2, config, pixel_size_um=pixel_size_um)
    near = np.zeros(len(curv), dtype=bool)
    if len(p.epi):
        near = np.min(np.abs(curv[:, :1] - p.epi[None, :, 0]), axis=1) <= 3
    merged = np.concatenate([p.epi, curv[~near]])
    keep = monotone_index(merged)
    return from_anchors(
        p.c1,
        p.c2,
        merged[keep],
        n_epipolar=int(np.sum(keep < len(p.epi))),
        min_pairs=config.min_pairs,
    )


def _fit_plane(points_um: np.ndarray, weights: np.ndarray, max_dev_um: float) -> np.ndarray:
    """Trimmed weighted fit of z = c0 + c1 x + c2 y; returns (c0, c1, c2).

    The bond lies on the sample plane but for its drape, so points further than
    ``max_dev_um`` from the plane of the others are wrong crossings (e.g. where the two
    views' skeletons differ at the junction); a few rounds drop them.
    """
    design = np.c_[np.ones(len(points_um)), points_um[:, :2]]
    inlier = np.ones(len(points_um), dtype=bool)
    coef = np.zeros(3)
    for _ in range(4):
        sw = np.sqrt(weights * inlier)
        # A straight fibre alone leaves the tilt across it undetermined: lstsq's least-norm
        # answer then keeps that tilt at zero.
        coef = np.linalg.lstsq(design * sw[:, None], points_um[:, 2] * sw, rcond=1e-9)[0]
        new = np.abs(points_um[:, 2] - design @ coef) <= max_dev_um
        if not np.any(new) or np.array_equal(new, inlier):
            break
        inlier = new
    return coef


def _depth_fill(
    p: _Crossings,
    P1: np.ndarray,
    P2: np.ndarray,
    plane: np.ndarray,
    *,
    sigma_px: float,
    min_support: float,
    max_dev_um: float,
) -> np.ndarray:
    """C2 partners of every C1 sample from a height profile fitted to the epipolar crossings.

    Each crossing triangulates to a height z whose error grows as 1 / sin(angle between fibre
    and epipolar line). The height above the sample ``plane`` along the fibre is a local
    quadratic fit weighted by sin^2 (`recon.polyline.local_quadratic_support`; a local line
    for skeleton pixels, whose centrelines carry no sigma), at the
    narrowest of the scales sigma, 4 sigma and 16 sigma with a support of ``min_support``
    crossings at right angles (where the fibre runs along the epipolar lines, or its
    centrelines are bridged across the overlap, the scale widens), between the outermost
    crossings only. Quadratic because the top
    fibre's drape is curved over about those scales: a local line flattens its crest by about
    curvature x sigma^2 / 2, most where the crest is bridged from the flanks at a wide scale
    (on 30 tuning bonds, seed 9911, the bond height's mean error -2.8 µm with a line, -2.1
    with the parabola; the centreline's median error 0.43 and 0.50 µm). It is interpolated
    where no scale has the support, held beyond the outermost crossings (a fibre that ends
    along the epipolar lines has no measure of its height there; a wide window fitted from
    one side carried the drape's flank on: 35 µm off over the last millimetre of a fibre of
    seed 8491, b0011), and zero where there is no crossing. Crossings further than
    ``max_dev_um`` from the plane are ignored. Each C1 ray is cut at its height and projected
    into C2, so every pair lies on its epipolar line.
    """
    c1 = p.c1
    i_rel = p.epi[:, 0].astype(np.int64)
    X = p.points_um
    above = X[:, 2] - (plane[0] + X[:, :2] @ plane[1:])
    w = p.sin_angle**2 * p.precision * (np.abs(above) <= max_dev_um)
    # Sub-pixel centrelines: the parabola (a line's bias on the drape dominates their noise);
    # skeleton pixels: the line (their quantisation noise, 4-5 µm of height per crossing, is
    # what a parabola would amplify).
    fit_height = local_quadratic_support if p.sigma1 is not None else _local_line
    s_all = np.arange(len(c1), dtype=np.float64)
    s_rel = i_rel.astype(np.float64)
    h = np.full(len(c1), np.nan)
    # Only between the outermost crossings that weigh: beyond them a wide window sees the
    # crossings on one side only, and its parabola (or line) would carry their curvature
    # (slope) on over what can be hundreds of samples along the epipolar lines. Beyond them
    # the height above the plane is held.
    inside = np.zeros(len(c1), dtype=bool)
    weighed = i_rel[w > 0]
    if len(weighed):
        inside[weighed[0] : weighed[-1] + 1] = True
    # Adaptive bandwidth: each sample takes the narrowest scale with enough support.
    for scale in (1.0, 4.0, 16.0):
        todo = np.isnan(h) & inside
        if not np.any(todo) or not len(s_rel):
            break
        fit, support = fit_height(s_rel, above[:, None], s_all[todo], sigma_px * scale, w)
        h[np.nonzero(todo)[0][support >= min_support]] = fit[support >= min_support, 0]
    ok = ~np.isnan(h)
    if np.any(ok) and not np.all(ok):
        h = np.interp(s_all, s_all[ok], h[ok])
    elif not np.any(ok):
        h = np.zeros(len(c1))
    # The plane height depends on x, y, which depend on the height: two rounds converge for
    # planes tilted by a few degrees.
    z = plane[0] + h
    for _ in range(3):
        xy = rays_at_height(P1, c1, z)[:, :2]
        z = plane[0] + xy @ plane[1:] + h
    return project(P2, rays_at_height(P1, c1, z))


def _local_line(
    s_in: np.ndarray, values: np.ndarray, s_out: np.ndarray, sigma: float, weights: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """`recon.polyline.local_linear_support` with the weights positional, as the quadratic."""
    return local_linear_support(s_in, values, s_out, sigma, weights=weights)
