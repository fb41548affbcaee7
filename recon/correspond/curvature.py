"""The paper's matcher (III.C): curvature extremes paired, the segments between divided equally.

Both fibres are smoothed and resampled at one pixel of arc length. Parameters not in Table I,
from the physics: k = 30 µm, about one fibre width (20-40 µm), since the skeleton's bends
shorter than a width are thinning noise; the Hanning window of 80 µm (2-3 widths) brings the
k-curvature noise of a skeleton wobbling by ~0.3 px down to about a degree; theta = 4 degrees,
a few times that noise, so only real bends make extremes. On synthetic bonds the curl gives few
extremes above that noise, and the equal sections between them err by pixels along the fibre.
"""

from __future__ import annotations

import itertools
import logging

import numpy as np

from recon.correspond.chain import monotone
from recon.correspond.config import FiberCorrespondence
from recon.params import CorrespondConfig
from recon.polyline import arc_length_um, point_at, smooth_resample

logger = logging.getLogger("fiberbond.correspond")


def match_fiber(
    fiber1_px: np.ndarray,
    fiber2_px: np.ndarray,
    config: CorrespondConfig,
    *,
    pixel_size_um: float,
) -> FiberCorrespondence | None:
    """Pair one fibre's C1 and C2 skeletons (K1, 2), (K2, 2) by their curvature extremes."""
    c1 = smooth_resample(fiber1_px, config.smooth_2d_px)
    c2 = smooth_resample(fiber2_px, config.smooth_2d_px)
    if min(len(c1), len(c2)) < 3:
        return None
    anchors = curvature_anchors(c1, c2, config, pixel_size_um=pixel_size_um)
    return from_anchors(c1, c2, anchors, n_epipolar=0, min_pairs=config.min_pairs)


def from_anchors(
    c1: np.ndarray, c2: np.ndarray, anchors: np.ndarray, *, n_epipolar: int, min_pairs: int
) -> FiberCorrespondence | None:
    """Pairs of two resampled fibres built on matched ``anchors`` (A, 2), or None if too few.

    ``n_epipolar`` of the anchors were placed by epipolar crossings (for the share reported).
    """
    pairs = pairs_from_anchors(anchors)
    if len(pairs) < min_pairs:
        logger.info("only %d pairs (need %d)", len(pairs), min_pairs)
        return None
    s1 = arc_length_um(c1)
    return FiberCorrespondence(
        m1_px=point_at(c1, pairs[:, 0]),
        m2_px=point_at(c2, pairs[:, 1]),
        s1_px=np.interp(pairs[:, 0], np.arange(len(c1), dtype=np.float64), s1),
        anchors=anchors,
        epipolar_share=n_epipolar / len(pairs),
    )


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


def _best_lag(a: np.ndarray, b: np.ndarray, *, max_lag: int) -> int:
    """Lag L (samples) maximising sum a[i] b[i - L] over |L| <= max_lag."""
    # numpy's direct correlation is scipy.signal.correlate's "full" mode for these lengths,
    # without the 0.6 s import of scipy.signal.
    xc = np.correlate(a - a.mean(), b - b.mean(), mode="full")
    lags = np.arange(-(len(b) - 1), len(a))
    ok = np.abs(lags) <= max_lag
    return int(lags[ok][np.argmax(xc[ok])])
