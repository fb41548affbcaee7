"""Point correspondences along a paired fibre (paper III.C): curvature and epipolar matchers.

Both matchers work on the skeletons smoothed and resampled at one pixel of arc length, and
return pixel pairs ordered along C1's fibre. The paper's matcher pairs peaks and troughs of the
smoothed k-curvature and divides the segments between them into equal sections; the epipolar
matcher puts each C1 point where its epipolar line crosses the same fibre in C2, and falls back
(``fallback``) where the fibre runs along the epipolar lines: to the curvature pairing, or
(default, more accurate) to a height profile fitted to the crossings it has.

Parameters not in Table I, from the physics: k = 30 µm, about one fibre width (20-40 µm),
since the skeleton's bends shorter than a width are thinning noise; the Hanning window of
80 µm (2-3 widths) brings the k-curvature noise of a skeleton wobbling by ~0.3 px down to
about a degree; theta = 4 degrees, a few times that noise, so only real bends make extremes.
On synthetic bonds the curl gives few extremes above that noise, and the equal sections between
them err by pixels along the fibre: where that is along the epipolar lines, every pixel is
about 10-14 µm of height, which is why the epipolar matcher is the default.
"""

from __future__ import annotations

import bisect
import itertools
import logging
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.signal import correlate
from scipy.spatial import KDTree

from recon.camera import project, triangulate
from recon.polyline import arc_length_um, local_linear_support, smooth_resample

logger = logging.getLogger("fiberbond.correspond")

Matcher = Literal["epipolar", "curvature"]
Fallback = Literal["depth", "curvature"]


@dataclass(frozen=True)
class CorrespondConfig:
    """Parameters of the correspondence matchers (not in Table I; see the module docstrings)."""

    matcher: Matcher = "epipolar"
    """Which matcher pairs the points: "epipolar" (default, more accurate) or "curvature"."""
    smooth_2d_px: float = 1.5
    """Gaussian sigma (px) smoothing each skeleton along its length before matching."""
    k_um: float = 30.0
    """Arm length k (µm) of the k-curvature, about one fibre width."""
    window_um: float = 80.0
    """Length (µm) of the Hanning window smoothing the k-curvature."""
    theta_deg: float = 4.0
    """An extreme of the curvature is kept if it differs by >= theta (deg) from the last kept."""
    epipolar_min_angle_deg: float = 10.0
    """An epipolar crossing counts only where fibre and epipolar line meet at >= this (deg)."""
    depth_sigma_um: float = 20.0
    """Gaussian sigma (µm along the fibre) of the weighted height fit of the "depth" fallback."""
    depth_min_support: float = 3.0
    """Least support of the height fit, in crossings at right angles, before interpolating."""
    depth_max_dev_um: float = 30.0
    """Crossings further than this (µm) from the fibre's sample-plane fit are outliers."""
    fallback: Fallback = "depth"
    """Where epipolar crossings are unreliable: "depth" (interpolate height) or "curvature"."""
    min_pairs: int = 20
    """Fewest pixel pairs a fibre needs; fewer gives reason "correspondence"."""


@dataclass(frozen=True)
class FiberCorrespondence:
    """Pixel pairs along one fibre, ordered along C1's fibre."""

    m1_px: np.ndarray  # (K, 2) C1 pixels
    m2_px: np.ndarray  # (K, 2) C2 pixels
    s1_px: np.ndarray  # (K,) arc length along the smoothed C1 fibre, px
    anchors: np.ndarray  # (A, 2) matched (C1, C2) sample indices the pairs were built on
    epipolar_share: float  # share of pairs placed by an epipolar crossing (0 for "curvature")


def k_curvature(points: np.ndarray, k: int) -> np.ndarray:
    """Signed k-curvature: the turning angle (rad) between p[i] - p[i-k] and p[i+k] - p[i].

    Indices are clamped at the ends, so arms shorten there. Positive turns are clockwise as
    displayed (image rows grow downwards).
    """
    n = len(points)
    i = np.arange(n)
    back = points[i] - points[np.maximum(i - k, 0)]
    ahead = points[np.minimum(i + k, n - 1)] - points[i]
    cross = back[:, 0] * ahead[:, 1] - back[:, 1] * ahead[:, 0]
    dot = np.einsum("ij,ij->i", back, ahead)
    return np.arctan2(cross, dot)


def hanning_smooth(signal: np.ndarray, length: int) -> np.ndarray:
    """Smooth with a normalised Hanning window of ``length`` samples (ends mirrored)."""
    length = max(int(length), 3)
    if signal.size < 2:
        return signal.copy()
    window = np.hanning(length + 2)[1:-1]
    window /= window.sum()
    pad = min(length // 2, signal.size - 1)
    padded = np.pad(signal, pad, mode="reflect")
    out = np.convolve(padded, window, mode="same")
    return out[pad : pad + signal.size]


def extrema(signal: np.ndarray, theta: float) -> tuple[np.ndarray, np.ndarray]:
    """Peaks and troughs of ``signal``, dropping those within ``theta`` of the last kept one.

    Returns
    -------
    indices : (E,) sample indices in increasing order.
    kind : (E,) +1 for a peak, -1 for a trough.
    """
    d = np.diff(signal)
    sign = np.sign(d)
    # Plateaus take the sign of the next non-flat step so a flat top counts once.
    for i in range(sign.size - 2, -1, -1):
        if sign[i] == 0:
            sign[i] = sign[i + 1]
    change = np.nonzero(sign[:-1] != sign[1:])[0] + 1
    kind = np.where(sign[change - 1] > 0, 1, -1)
    keep_idx: list[int] = []
    keep_kind: list[int] = []
    for i, k in zip(change, kind, strict=True):
        if sign[i - 1] == 0:
            continue
        if keep_idx and abs(signal[i] - signal[keep_idx[-1]]) < theta:
            continue
        keep_idx.append(int(i))
        keep_kind.append(int(k))
    return np.array(keep_idx, dtype=np.int64), np.array(keep_kind, dtype=np.int64)


def curvature_anchors(
    c1: np.ndarray, c2: np.ndarray, config: CorrespondConfig, *, pixel_size_um: float
) -> np.ndarray:
    """Match the curvature extremes of two resampled fibres (III.C); ends included.

    The lag of the best cross-correlation of the smoothed k-curvature signals predicts where a
    C1 extreme lies in C2; it is matched to the nearest C2 extreme of the same kind within half
    a window, one to one (the closest wins), and the matches are kept monotone.

    Returns
    -------
    (A, 2) matched sample indices (C1, C2), increasing in both columns.
    """
    k = max(round(config.k_um / pixel_size_um), 1)
    window = max(round(config.window_um / pixel_size_um), 3)
    theta = np.deg2rad(config.theta_deg)
    kap1 = hanning_smooth(k_curvature(c1, k), window)
    kap2 = hanning_smooth(k_curvature(c2, k), window)
    lag = _best_lag(kap1, kap2, max_lag=max(window, int(0.1 * min(c1.shape[0], c2.shape[0]))))
    e1, kind1 = extrema(kap1, theta)
    e2, kind2 = extrema(kap2, theta)
    tol = window / 2
    best: dict[int, tuple[float, int]] = {}
    for i, kind in zip(e1, kind1, strict=True):
        same = e2[kind2 == kind]
        if same.size == 0:
            continue
        gap = np.abs(same - (i - lag))
        j = int(np.argmin(gap))
        if gap[j] <= tol and (int(same[j]) not in best or gap[j] < best[int(same[j])][0]):
            best[int(same[j])] = (float(gap[j]), int(i))
    inner = sorted((i, j) for j, (_, i) in best.items())
    anchors = [(0, 0), *inner, (c1.shape[0] - 1, c2.shape[0] - 1)]
    return monotone(np.array(anchors, dtype=np.float64))


def pairs_from_anchors(anchors: np.ndarray) -> np.ndarray:
    """Divide each segment between anchors into equal sections and pair the borders (III.C).

    Each segment gets as many sections as the longer side has samples, so every sample of
    either fibre is near a border.

    Returns
    -------
    (K, 2) fractional sample indices (C1, C2), anchors included.
    """
    out = [anchors[:1]]
    for (i0, j0), (i1, j1) in itertools.pairwise(anchors):
        n = max(int(np.ceil(max(i1 - i0, j1 - j0))), 1)
        t = np.arange(1, n + 1) / n
        out.append(np.c_[i0 + t * (i1 - i0), j0 + t * (j1 - j0)])
    return np.concatenate(out)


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
    ``max_jump`` samples.

    Returns
    -------
    j : (n1,) fractional C2 sample index, NaN where no crossing.
    sin_angle : (n1,) sine of the angle between fibre and line there (0 where no crossing).
    """
    lines = np.c_[c1, np.ones(len(c1))] @ F.T  # (n1, 3): a u + b v + c = 0 in C2
    norm = np.hypot(lines[:, 0], lines[:, 1])
    lines = lines / norm[:, None]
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
    sin_angle = np.zeros(len(c1))
    has = ~np.isnan(j)
    seg = np.minimum(np.floor(j[has]).astype(np.int64), len(c2) - 2)
    tangent = c2[seg + 1] - c2[seg]
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-12)
    sin_angle[has] = np.abs(np.einsum("ij,ij->i", tangent, lines[has, :2]))
    return j, sin_angle


@dataclass(frozen=True)
class _Crossings:
    """One fibre's resampled skeletons and its reliable epipolar crossings."""

    c1: np.ndarray  # (n1, 2) smoothed C1 fibre, 1 px apart
    c2: np.ndarray  # (n2, 2) smoothed C2 fibre
    curv: np.ndarray  # (A, 2) curvature anchors (C1, C2 sample indices)
    epi: np.ndarray  # (E, 2) monotone reliable crossings (C1 index, fractional C2 index)
    sin_angle: np.ndarray  # (E,) sine of the crossing angle of each
    points_um: np.ndarray  # (E, 3) the crossings triangulated


def match_fibers(
    fibers1_px: tuple[np.ndarray, ...],
    fibers2_px: tuple[np.ndarray, ...],
    P1: np.ndarray,
    P2: np.ndarray,
    config: CorrespondConfig,
    *,
    pixel_size_um: float,
    t_c_px: np.ndarray,
) -> tuple[FiberCorrespondence | None, ...]:
    """Pair the points of each fibre seen in C1 and C2 (partners ordered the same way).

    The fibres of one bond share the sample plane, so the "depth" fallback fits that plane
    to the reliable crossings of all of them: a fibre running along the epipolar lines then
    still gets the plane's tilt.

    Parameters
    ----------
    fibers1_px, fibers2_px : (K1, 2), (K2, 2) skeleton pixels of each fibre in C1 and C2.
    P1, P2 : (3, 4) camera matrices of C1 and C2 in one frame (for the epipolar geometry).
    config : matcher choice and parameters.
    pixel_size_um : µm per pixel, converting the µm parameters to samples.
    t_c_px : (2,) the C1 -> C2 translation, for the first guess of the epipolar matcher.

    Returns
    -------
    Per fibre the pairs, or None when fewer than ``config.min_pairs`` could be made.
    """
    prepared = [
        _prepare(
            np.asarray(f1, float),
            np.asarray(f2, float),
            P1,
            P2,
            config,
            pixel_size_um=pixel_size_um,
            t_c_px=t_c_px,
        )
        for f1, f2 in zip(fibers1_px, fibers2_px, strict=True)
    ]
    plane = None
    if config.matcher == "epipolar" and config.fallback == "depth":
        usable = [p for p in prepared if p is not None and len(p.epi)]
        if usable:
            plane = _fit_plane(
                np.concatenate([p.points_um for p in usable]),
                np.concatenate([p.sin_angle**2 for p in usable]),
                config.depth_max_dev_um,
            )
    return tuple(
        None if p is None else _pairs(p, P1, P2, config, plane, pixel_size_um=pixel_size_um)
        for p in prepared
    )


def match_fiber(
    fiber1_px: np.ndarray,
    fiber2_px: np.ndarray,
    P1: np.ndarray,
    P2: np.ndarray,
    config: CorrespondConfig,
    *,
    pixel_size_um: float,
    t_c_px: np.ndarray,
) -> FiberCorrespondence | None:
    """Pair the points of one fibre alone (its own crossings give its plane); see `match_fibers`."""
    return match_fibers((fiber1_px,), (fiber2_px,), P1, P2, config, pixel_size_um=pixel_size_um,
                        t_c_px=t_c_px)[0]  # fmt: skip


def _prepare(
    fiber1_px: np.ndarray,
    fiber2_px: np.ndarray,
    P1: np.ndarray,
    P2: np.ndarray,
    config: CorrespondConfig,
    *,
    pixel_size_um: float,
    t_c_px: np.ndarray,
) -> _Crossings | None:
    c1 = smooth_resample(fiber1_px, config.smooth_2d_px)
    c2 = smooth_resample(fiber2_px, config.smooth_2d_px)
    if min(len(c1), len(c2)) < 3:
        return None
    curv = curvature_anchors(c1, c2, config, pixel_size_um=pixel_size_um)
    empty = np.zeros((0, 2))
    if config.matcher != "epipolar":
        return _Crossings(c1, c2, curv, empty, np.zeros(0), np.zeros((0, 3)))
    _, guess = KDTree(c2).query(c1 - np.asarray(t_c_px, float).reshape(2))
    window = max(round(config.window_um / pixel_size_um), 3)
    j, sin_angle = epipolar_crossings(
        c1, c2, fundamental_matrix(P1, P2), np.asarray(guess, float), max_jump=2.0 * window
    )
    good = np.nonzero(sin_angle >= np.sin(np.deg2rad(config.epipolar_min_angle_deg)))[0]
    good = good[monotone_index(np.c_[good, j[good]])]
    epi = np.c_[good, j[good]]
    points = triangulate(P1, P2, c1[good], _at(c2, j[good])) if len(good) else np.zeros((0, 3))
    return _Crossings(c1, c2, curv, epi, sin_angle[good], points)


def _pairs(
    p: _Crossings,
    P1: np.ndarray,
    P2: np.ndarray,
    config: CorrespondConfig,
    plane: np.ndarray | None,
    *,
    pixel_size_um: float,
) -> FiberCorrespondence | None:
    s1 = arc_length_um(p.c1)
    if config.matcher == "epipolar" and config.fallback == "depth" and plane is not None:
        if len(p.c1) < config.min_pairs:
            return None
        m2 = _depth_fill(p, P1, P2, plane, sigma_px=config.depth_sigma_um / pixel_size_um,
                         min_support=config.depth_min_support,
                         max_dev_um=config.depth_max_dev_um)  # fmt: skip
        return FiberCorrespondence(p.c1, m2, s1, p.epi, len(p.epi) / len(p.c1))
    if config.matcher == "epipolar":
        # The curvature anchors fill the stretches the epipolar lines cannot resolve.
        near = np.zeros(len(p.curv), dtype=bool)
        if len(p.epi):
            near = np.min(np.abs(p.curv[:, :1] - p.epi[None, :, 0]), axis=1) <= 3
        merged = np.concatenate([p.epi, p.curv[~near]])
        keep = monotone_index(merged)
        anchors = merged[keep]
        n_epi = int(np.sum(keep < len(p.epi)))
    else:
        anchors = p.curv
        n_epi = 0
    pairs = pairs_from_anchors(anchors)
    if len(pairs) < config.min_pairs:
        logger.info("only %d pairs (need %d)", len(pairs), config.min_pairs)
        return None
    return FiberCorrespondence(
        m1_px=_at(p.c1, pairs[:, 0]),
        m2_px=_at(p.c2, pairs[:, 1]),
        s1_px=np.interp(pairs[:, 0], np.arange(len(p.c1), dtype=np.float64), s1),
        anchors=anchors,
        epipolar_share=n_epi / len(pairs),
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
    linear fit weighted by sin^2, at the narrowest of the scales sigma, 4 sigma and 16 sigma
    with a support of ``min_support`` crossings at right angles (where the fibre runs along
    the epipolar lines the scale widens); it is interpolated where no scale has the support
    (held beyond the outermost), and zero where none has. Crossings further than
    ``max_dev_um`` from the plane are ignored. Each C1 ray is cut at its height and projected
    into C2, so every pair lies on its epipolar line.
    """
    c1 = p.c1
    i_rel = p.epi[:, 0].astype(np.int64)
    X = p.points_um
    above = X[:, 2] - (plane[0] + X[:, :2] @ plane[1:])
    w = p.sin_angle**2 * (np.abs(above) <= max_dev_um)
    s_all = np.arange(len(c1), dtype=np.float64)
    s_rel = i_rel.astype(np.float64)
    h = np.full(len(c1), np.nan)
    # Adaptive bandwidth: each sample takes the narrowest scale with enough support.
    for scale in (1.0, 4.0, 16.0):
        todo = np.isnan(h)
        if not np.any(todo) or not len(s_rel):
            break
        fit, support = local_linear_support(s_rel, above[:, None], s_all[todo], sigma_px * scale, w)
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
        xy = _ray_at_height(P1, c1, z)[:, :2]
        z = plane[0] + xy @ plane[1:] + h
    return project(P2, _ray_at_height(P1, c1, z))


def _ray_at_height(P: np.ndarray, m_px: np.ndarray, z_um: np.ndarray) -> np.ndarray:
    """Points (N, 3) where the rays of pixels ``m_px`` through P reach height ``z_um``."""
    r1 = m_px[:, :1] * P[2] - P[0]  # (N, 4): r . [X, Y, Z, 1] = 0
    r2 = m_px[:, 1:2] * P[2] - P[1]
    A = np.stack([r1[:, :2], r2[:, :2]], axis=1)  # (N, 2, 2) in X, Y
    b = -np.stack([r1[:, 2] * z_um + r1[:, 3], r2[:, 2] * z_um + r2[:, 3]], axis=1)
    xy = np.linalg.solve(A, b[:, :, None])[:, :, 0]
    return np.c_[xy, z_um]


def monotone(pairs: np.ndarray) -> np.ndarray:
    """Keep the longest chain of pairs strictly increasing in both of the first two columns."""
    return pairs[monotone_index(pairs)]


def monotone_index(pairs: np.ndarray) -> np.ndarray:
    """Row indices of the longest chain strictly increasing in columns 0 and 1, in order."""
    n = len(pairs)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    # Sorting ties in column 0 by decreasing column 1 makes a strictly increasing run of
    # column 1 also strictly increasing in column 0 (the classic 2D longest-chain trick).
    order = np.lexsort((-pairs[:, 1], pairs[:, 0]))
    tails: list[int] = []
    tail_vals: list[float] = []
    prev = np.full(n, -1)
    for i in order:
        pos = bisect.bisect_left(tail_vals, pairs[i, 1])
        if pos > 0:
            prev[i] = tails[pos - 1]
        if pos == len(tails):
            tails.append(int(i))
            tail_vals.append(float(pairs[i, 1]))
        else:
            tails[pos] = int(i)
            tail_vals[pos] = float(pairs[i, 1])
    chain = []
    i = tails[-1]
    while i >= 0:
        chain.append(i)
        i = prev[i]
    return np.array(chain[::-1], dtype=np.int64)


def _best_lag(a: np.ndarray, b: np.ndarray, *, max_lag: int) -> int:
    """Lag L (samples) maximising sum a[i] b[i - L] over |L| <= max_lag."""
    xc = correlate(a - a.mean(), b - b.mean(), mode="full")
    lags = np.arange(-(len(b) - 1), len(a))
    ok = np.abs(lags) <= max_lag
    return int(lags[ok][np.argmax(xc[ok])])


def _at(points: np.ndarray, index: np.ndarray) -> np.ndarray:
    """Points at fractional sample indices of a polyline, by linear interpolation."""
    i = np.clip(np.floor(index).astype(np.int64), 0, len(points) - 2)
    t = (index - i)[:, None]
    return points[i] * (1 - t) + points[i + 1] * t
