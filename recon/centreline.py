"""Sub-pixel fibre centrelines from the grey image: edge pairs across the fibre (III.C input).

A skeleton pixel is the medial axis of a thresholded mask: quantised to the pixel grid and, at
the crossing, pulled onto the medial axis of the X the two fibres make. With the cameras about
8 degrees apart a fifth of a pixel of disparity is 2-3 µm of height, so the stereo stages need
the centreline to a small fraction of a pixel. A fibre imaged between crossed polarizers is a
band of nearly even brightness whose two edges are blurred by the optics; the centre of the
band is the midpoint of its two edges, whatever the band's brightness, texture or the blur
(a symmetric blur moves both edges' gradient maxima alike). So each sample of the smoothed
skeleton is refined by a profile across the fibre, along the normal:

- the grey image is sampled bilinearly every half pixel along the normal, out to
  ``half_window_px``, and the profile smoothed by a Gaussian of one pixel;
- the rising edge is the largest positive slope on one side of the sample, the falling edge the
  most negative slope on the other (each to sub-sample precision by a parabola through the
  three samples about the extreme); the centre is their midpoint, the width their distance;
- the centre's 1-sigma uncertainty is that of the two edges, each the profile's noise over the
  slope at the edge (a noisier or fainter edge places its centre less well);
- a sample is kept only if both edges are clear (slope above ``min_slope_noise`` noise levels)
  and its width within ``width_tolerance`` of the fibre's median width: across the crossing,
  or where dust or the other fibre falls inside the profile, the edges found are not this
  fibre's;
- the kept centres are smoothed along the fibre by a local linear fit weighted by their inverse
  variance (`recon.polyline.local_linear`), at the narrowest of a few scales with enough
  support, so a stretch without kept samples (the overlap of the two fibres, where the lower
  fibre is hidden) is bridged from the fibre's visible arms on both sides, not taken from the
  skeleton. Inside the overlap the fibre seen through or over the other one often still shows
  its two edges (the overlap is brighter or darker than either fibre alone); where it does, its
  own centre is measured there too.

Two passes: the second profiles along the normals of the first pass's centreline, so an oblique
skeleton near the crossing does not tilt the profile.

Everything is numpy over all samples of a fibre at once (one ``cv2.remap`` per pass).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from recon.polyline import arc_length_um, local_linear, local_quadratic_support, smooth_resample

STEP_PX = 0.5
"""Sampling step along the normal (px)."""
PROFILE_SIGMA_PX = 1.0
"""Gaussian sigma (px) smoothing each profile before its slopes are taken."""
SCALES = (1.0, 3.0, 9.0)
"""Multiples of the smoothing scale tried, narrowest first, before a sample counts as bridged."""
MIN_SUPPORT = 2.0
"""Least summed weight (in samples of the reference uncertainty) of a smoothing scale."""
MAX_EDGE_RATIO = 2.0
"""Largest ratio of the slopes at a kept sample's two edges."""
MIN_RUN = 6
"""Fewest consecutive kept samples that count: isolated pairs near the crossing are chance."""
SIGMA_FLOOR_PX = 0.05
"""Least 1-sigma of a measured centre: the profile noise misses the systematic part (edge
shading, the skeleton's curvature), measured as 0.03 px median error on rendered bonds."""
BRIDGE_PX = 0.25
"""Least 1-sigma of a bridged centre (no edge pair of its own): p90 of the bridges' error."""
SKELETON_PX = 1.0 / np.sqrt(12.0)
"""1-sigma (px) across the fibre of a skeleton pixel (its quantisation): the most a centreline
sample's position is uncertain, whatever weight a fit gives it (the 1 px of a fibre left on its
skeleton is a weight, not a measurement)."""
OUTLIER_PX = 0.25
"""A kept centre further than this (px) from the smoothed centreline of the others is dropped."""


@dataclass(frozen=True)
class Centreline:
    """One fibre's sub-pixel centreline in one view, ordered like the skeleton it refines."""

    points_px: np.ndarray  # (K, 2) float64 [u, v], 1 px of arc apart
    sigma_px: np.ndarray  # (K,) 1-sigma uncertainty across the fibre (bridged samples: larger)
    measured: np.ndarray  # (K,) bool, the sample's own edge pair was kept (False: bridged)
    width_px: float  # median width of the kept samples (NaN when none)


def refine_centreline(
    image: np.ndarray,
    fiber_px: np.ndarray,
    *,
    half_window_px: float,
    smooth_px: float = 1.5,
    along_sigma_px: float = 2.0,
    min_slope_noise: float = 4.0,
    width_tolerance: float = 0.25,
) -> Centreline:
    """Locate one fibre's centreline to sub-pixel precision from its edges in ``image``.

    Parameters
    ----------
    image : (H, W) grey image (uint8 or float), fibres bright on dark.
    fiber_px : (K0, 2) the fibre's skeleton pixels ``[u, v]``, ordered end to end.
    half_window_px : how far (px) each side of the skeleton the profile reaches: more than half
        the widest fibre plus the blur.
    smooth_px : Gaussian sigma (px) smoothing the skeleton before its normals are taken.
    along_sigma_px : Gaussian sigma (px of arc) of the weighted smoothing of the centres.
    min_slope_noise : least slope at an edge, in profile noise levels per pixel.
    width_tolerance : largest relative difference from the median width of a kept sample.

    Returns
    -------
    Centreline
        At least 2 points; where no sample could be kept the smoothed skeleton itself, with
        ``measured`` all False and the sigma of a pixel.
    """
    line = smooth_resample(np.asarray(fiber_px, dtype=np.float64), smooth_px)
    if len(line) < 3:
        return Centreline(line, np.full(len(line), 1.0), np.zeros(len(line), bool), float("nan"))
    # Only the fibre's bounding box (and the profiles' reach) is converted to float.
    pad = int(np.ceil(half_window_px)) + 4
    height, width_img = image.shape
    u0, v0 = (max(int(np.floor(line[:, k].min())) - pad, 0) for k in (0, 1))
    u1 = min(int(np.ceil(line[:, 0].max())) + pad + 1, width_img)
    v1 = min(int(np.ceil(line[:, 1].max())) + pad + 1, height)
    origin = np.array([u0, v0], dtype=np.float64)
    img = np.ascontiguousarray(image[v0:v1, u0:u1], dtype=np.float32)
    line = line - origin
    offsets = np.arange(-half_window_px, half_window_px + STEP_PX / 2, STEP_PX)
    centre, sigma, width = _edge_pairs(img, line, offsets, min_slope_noise, width_tolerance)
    refined, out_sigma, measured = _smooth_centres(line, centre, sigma, along_sigma_px)
    centre, sigma, width = _edge_pairs(img, refined, offsets, min_slope_noise, width_tolerance)
    refined, out_sigma, measured = _smooth_centres(refined, centre, sigma, along_sigma_px)
    kept = width[np.isfinite(sigma)]
    median_width = float(np.median(kept)) if kept.size else np.nan
    return Centreline(refined + origin, out_sigma, measured, median_width)


def refine_fibers(
    image: np.ndarray, fibers_px: tuple[np.ndarray, ...], *, w_um: float, pixel_size_um: float
) -> tuple[Centreline, ...]:
    """`refine_centreline` of each fibre of one view, the profile reaching 0.75 W each side.

    The profile reaches past half the widest fibre (Table I's W) by its own half again: the blur.
    """
    reach_px = 0.75 * w_um / pixel_size_um
    return tuple(refine_centreline(image, f, half_window_px=reach_px) for f in fibers_px)


def _normals(line: np.ndarray) -> np.ndarray:
    """(K, 2) unit normals of a polyline (its tangent turned by +90 degrees)."""
    tangent = np.gradient(line, axis=0)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-12)
    return np.c_[-tangent[:, 1], tangent[:, 0]]


def _edge_pairs(
    img: np.ndarray,
    line: np.ndarray,
    offsets: np.ndarray,
    min_slope_noise: float,
    width_tolerance: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Edge-pair centres across the fibre at each sample of ``line``.

    Returns
    -------
    centre : (K, 2) midpoints of the edge pairs (the sample itself where none).
    sigma : (K,) their 1-sigma uncertainty, px (inf where the pair is not kept).
    width : (K,) edge-to-edge distance, px (NaN where none).
    """
    normal = _normals(line)
    # The (K, T) sample points, u and v each computed in float64 then rounded (as a (K, T, 2)
    # grid would give them, without that temporary and its strided copies).
    map_u = (line[:, 0, None] + offsets[None, :] * normal[:, 0, None]).astype(np.float32)
    map_v = (line[:, 1, None] + offsets[None, :] * normal[:, 1, None]).astype(np.float32)
    profile = cv2.remap(img, map_u, map_v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    sigma = PROFILE_SIGMA_PX / STEP_PX
    size = 2 * int(np.ceil(4 * sigma)) + 1
    profile = cv2.GaussianBlur(
        profile, (size, 1), sigma, sigmaY=0.0, borderType=cv2.BORDER_REPLICATE
    )
    slope = np.gradient(profile.astype(np.float64), STEP_PX, axis=1)  # DN per px
    # The noise of a smoothed profile's slope, from the slopes far out on both sides (mostly
    # background); a robust spread, so the odd dust or neighbouring fibre does not inflate it.
    outer = np.r_[slope[:, :3].ravel(), slope[:, -3:].ravel()]
    noise = max(1.4826 * float(np.median(np.abs(outer - np.median(outer)))), 0.05)
    mid = len(offsets) // 2
    left = np.argmax(slope[:, : mid + 1], axis=1)
    right = mid + np.argmin(slope[:, mid:], axis=1)
    t_left, peak_left = _parabola_peak(slope, left, offsets)
    t_right, peak_right = _parabola_peak(-slope, right, offsets)
    width = t_right - t_left
    sigma_left = noise / np.maximum(peak_left, 1e-9)
    sigma_right = noise / np.maximum(peak_right, 1e-9)
    sigma = 0.5 * np.hypot(sigma_left, sigma_right)
    clear = (peak_left >= min_slope_noise * noise) & (peak_right >= min_slope_noise * noise)
    clear &= (left > 0) & (right < len(offsets) - 1)
    # Two edges of one fibre over one background are alike; a much stronger edge on one side
    # means the other side borders something else (the other fibre, dust).
    clear &= np.abs(np.log(np.maximum(peak_left, 1e-9) / np.maximum(peak_right, 1e-9))) <= np.log(
        MAX_EDGE_RATIO
    )
    median_width = float(np.median(width[clear])) if np.any(clear) else np.nan
    clear &= np.abs(width - median_width) <= width_tolerance * median_width
    offset = 0.5 * (t_left + t_right)
    centre = line + np.where(clear, offset, 0.0)[:, None] * normal
    return centre, np.where(clear, sigma, np.inf), np.where(clear, width, np.nan)


def _parabola_peak(
    values: np.ndarray, index: np.ndarray, offsets: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Sub-sample position (px) and height of the maximum of each row at ``index``."""
    rows = np.arange(len(values))
    i = np.clip(index, 1, values.shape[1] - 2)
    y0, y1, y2 = values[rows, i - 1], values[rows, i], values[rows, i + 1]
    den = y0 - 2 * y1 + y2
    with np.errstate(divide="ignore", invalid="ignore"):
        shift = np.where(den < 0, 0.5 * (y0 - y2) / den, 0.0)
    shift = np.clip(shift, -0.5, 0.5)
    peak = y1 - 0.25 * (y0 - y2) * shift
    return offsets[i] + shift * STEP_PX, peak


def _long_runs(mask: np.ndarray, min_run: int) -> np.ndarray:
    """``mask`` without its runs of True shorter than ``min_run``."""
    edges = np.diff(np.r_[0, mask.astype(np.int8), 0])
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    out = np.zeros(len(mask), dtype=bool)
    for a, b in zip(
        starts[stops - starts >= min_run], stops[stops - starts >= min_run], strict=True
    ):
        out[a:b] = True
    return out


def _smooth_centres(
    line: np.ndarray, centre: np.ndarray, sigma: np.ndarray, along_sigma_px: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverse-variance weighted local linear smoothing of the kept centres along the fibre.

    Each sample takes the narrowest of `SCALES` whose summed weight reaches `MIN_SUPPORT`
    samples of `SIGMA_FLOOR_PX`; samples no scale supports keep the skeleton's position.
    The result is resampled at 1 px of arc. Returns the points, their sigma (the fit's standard
    error, at least `SIGMA_FLOOR_PX` at the narrowest scale and `BRIDGE_PX` at a wider one,
    and a pixel where nothing supports it) and whether each sample's own edge pair was kept.
    """
    kept = np.isfinite(sigma)
    if not np.any(kept):
        return line, np.full(len(line), 1.0), kept
    s = arc_length_um(line)
    kept &= _long_runs(kept, MIN_RUN)
    if not np.any(kept):
        return line, np.full(len(line), 1.0), kept
    # Inverse variance with the floor's precision counting as one sample: the profile noise
    # alone would let a single sharp edge pair outweigh its neighbours.
    ref = SIGMA_FLOOR_PX
    weight = np.where(kept, np.minimum((ref / np.where(kept, sigma, 1.0)) ** 2, 1.0), 0.0)
    # One round of outlier rejection: a centre far off the line through its neighbours had
    # edges that were not this fibre's (mostly next to the crossing).
    fit = local_linear(s, centre, s, along_sigma_px * SCALES[1], weights=weight)
    off = np.linalg.norm(centre - fit, axis=1) > OUTLIER_PX
    kept &= ~off
    weight[off] = 0.0
    if not np.any(kept):
        return line, np.full(len(line), 1.0), kept
    out = line.copy()
    out_sigma = np.full(len(line), 1.0)
    todo = np.ones(len(line), dtype=bool)
    for scale in SCALES:
        idx = np.flatnonzero(todo)
        if not idx.size:
            break
        fit, support = local_quadratic_support(s, centre, s[idx], along_sigma_px * scale, weight)
        ok = support >= MIN_SUPPORT
        out[idx[ok]] = fit[ok]
        floor = SIGMA_FLOOR_PX if scale == SCALES[0] else BRIDGE_PX
        out_sigma[idx[ok]] = np.maximum(ref / np.sqrt(support[ok]), floor)
        todo[idx[ok]] = False
    refined = smooth_resample(out, 0.0)
    s_out = arc_length_um(refined)
    s_in = arc_length_um(out)
    scale_s = s_in[-1] / max(s_out[-1], 1e-12)
    sigma_out = np.interp(s_out * scale_s, s_in, out_sigma)
    measured = np.interp(s_out * scale_s, s_in, kept.astype(float)) > 0.5
    return refined, sigma_out, measured
