"""Dot-grid detection: sub-pixel dot centres, the marked origin and the grid's orientation.

A grid is ``n_x`` by ``n_y`` dots at ``pitch_um``; dot ``(i, j)`` sits at ``(i, j) * pitch_um``
in the grid's own plane. The origin dot ``(0, 0)`` is larger than the others and the dot
``(1, 0)`` is left out, which fixes the origin and both axes (no symmetry of the lattice maps
that pattern onto itself), whatever the layout and however the grid is turned in the image.

The grids are glued to the gripper jaws (seed paper, Section II.A), so an image also shows the
jaw (a bright body around and partly behind the grid, reaching out of view), other grippers,
dust and uneven light. Dots are therefore found by their contrast against their own local
surround, not a global background: the surround is the image's grey opening by a square wider
than the origin dot, which keeps every bright structure wider than that (a jaw, its edges, a
gradient) and removes the dots. Candidate blobs are kept when their size fits the grid's
projected dot or origin diameter (the scale is measured from the image: dots of one size whose
neighbours sit pitch / diameter of their diameters away) and their shape is round, convex and
fills its enclosing circle; the lattice is then fitted to those candidates alone, and every
other blob is ignored and listed.

Dust on the mark, or the mark on a jaw's edge, can spoil the one dot that fixes the orientation:
the grid is then read from the left-out dot (1, 0) beside the empty origin node and the extent
of the dots seen (`_interpret`). The homography is fitted robustly (`_robust_homography`): a dot
straddling a jaw's edge ramp is pulled a fraction of a pixel towards the jaw, the same way in
every image of its gripper, and is left out rather than allowed to shift the origin.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Literal

import cv2
import numpy as np

GridReason = Literal["no-dots", "out-of-view", "no-origin", "ambiguous", "layout"]

MISSING_INDEX = (1, 0)


@dataclass(frozen=True)
class GridLayout:
    """A dot grid: ``n_x`` x ``n_y`` dots, origin dot larger, dot (1, 0) left out."""

    n_x: int
    n_y: int
    pitch_um: float = 250.0
    dot_diameter_um: float = 75.0
    origin_diameter_um: float = 120.0

    @property
    def index(self) -> np.ndarray:
        """Grid indices ``(i, j)`` of the dots present, origin first, (K, 2) int."""
        ij = [(i, j) for j in range(self.n_y) for i in range(self.n_x) if (i, j) != MISSING_INDEX]
        return np.array(ij, dtype=np.int64)

    @property
    def diameters_um(self) -> np.ndarray:
        """Diameter of each dot of `index`, (K,) µm."""
        d = np.full(len(self.index), self.dot_diameter_um)
        d[0] = self.origin_diameter_um
        return d


#: The grippers' grids (seed paper, Section II.A): 3x6 north, 5x4 south, 4x5 west.
GRIPPER_LAYOUTS = {"N": GridLayout(3, 6), "S": GridLayout(5, 4), "W": GridLayout(4, 5)}
#: The test target on the sample plane, for t_c and the stage axis.
TARGET_LAYOUT = GridLayout(7, 7, pitch_um=400.0)


@dataclass(frozen=True)
class DetectorConfig:
    """Settings of the dot detector."""

    threshold_sigma: float = 6.0
    """Blob threshold above the local surround, in image noise standard deviations."""
    min_threshold_dn: float = 12.0
    """Smallest blob threshold above the local surround, grey levels (DN)."""
    size_tolerance: float = 0.25
    """Largest relative deviation of a blob's diameter from the dot's or the origin's."""
    min_fill: float = 0.78
    """Smallest share of its smallest enclosing circle a dot fills (a square fills 0.64)."""
    min_convexity: float = 0.9
    """Smallest ratio of a dot's area to that of its convex hull."""
    min_axis_ratio: float = 0.7
    """Smallest ratio of a dot's minor to major axis (second moments)."""
    max_missing_dots: int = 2
    """Dots of the layout that may always be hidden (by dust or a glint) inside the view; more
    while the dots seen still determine the grid (`_determined`)."""
    dot_noise_floor_px: float = 0.03
    """Smallest standard deviation of a dot centre (per axis) assumed by the outlier test, px."""
    outlier_sigma: float = 3.7
    """A dot further off the homography of the others than this many standard deviations of
    the image's dot centres is left out of the fit (3.7: 1 in 1000 for a 2D Gaussian)."""


BlobReason = Literal["border", "size", "shape", "off-lattice"]


@dataclass(frozen=True)
class IgnoredBlob:
    """A bright blob that is not a dot of the grid, and why."""

    centre_px: tuple[float, float]
    diameter_px: float  # diameter of the disc of the blob's half-contrast area
    reason: BlobReason


@dataclass(frozen=True)
class GridDetection:
    """One image's dot grid; ``reason`` is None when found, else why it was rejected."""

    reason: GridReason | None
    detail: str
    origin_px: np.ndarray  # (2,) [u, v] of the grid origin; NaN when rejected
    dots_px: np.ndarray  # (K, 2) sub-pixel dot centres, in `index` order
    index: np.ndarray  # (K, 2) int grid index (i, j) of each dot
    homography: np.ndarray  # (3, 3) grid plane µm -> pixels; NaN when rejected
    fit_rms_px: float  # RMS distance of the dots from the fitted homography
    ignored: tuple[IgnoredBlob, ...] = field(default=())  # blobs that are not the grid's dots
    missing: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=np.int64))
    """(M, 2) indices of layout dots not used (hidden inside the view, or off the others)."""
    origin_sigma_px: float = float("nan")
    """Standard error (per axis) of `origin_px`, from the dots' scatter about the homography
    propagated through its fit; NaN when rejected."""

    @property
    def found(self) -> bool:
        """Whether the grid was found."""
        return self.reason is None


@dataclass(frozen=True)
class _Blob:
    centre: np.ndarray  # (2,) background-subtracted intensity-weighted centroid
    diameter_px: float
    fill: float
    convexity: float
    axis_ratio: float
    border: bool


def detect_grid(
    image: np.ndarray, layout: GridLayout, *, config: DetectorConfig | None = None
) -> GridDetection:
    """Find the dot grid of ``layout`` in a greyscale image (bright dots on a darker surround).

    Dot centres are intensity-weighted centroids of the contrast above the local surround; the
    origin pixel is the image of grid point (0, 0) under the homography fitted to the dots
    that agree with it (`_robust_homography`), which averages the centroid noise of every dot.
    The grid is rejected, with a reason, when no grid-like dots are found, the layout reaches
    out of view, neither the origin mark nor the left-out dot and the grid's extent fix the
    orientation, two grids fit, or the dots do not form this layout.

    Parameters
    ----------
    image : (H, W) greyscale image.
    layout : the grid to look for.
    config : detector settings.

    Returns
    -------
    GridDetection, with ``reason`` None when the grid was found; ``ignored`` lists the blobs
    that were not taken as the grid's dots, with why.
    """
    config = config or DetectorConfig()
    img = np.asarray(image)
    if img.ndim != 2:
        raise ValueError(f"expected a greyscale (H, W) image, got shape {img.shape}")
    img = img.astype(np.float32)
    h, w = img.shape
    # A first look through a wide opening, at a resolution that keeps a dot over ten pixels
    # wide in any field these optics give, only measures the dots' size in pixels.
    f = max(1, w // 1200)
    small = cv2.resize(img, (w // f, h // f), interpolation=cv2.INTER_AREA) if f > 1 else img
    coarse = _blobs(small, _odd(max(15, w // (10 * f))), 1.0, config, lines=False)
    scale = _dot_diameter(coarse, layout, config)
    if scale is None:
        if any(b.border for b in coarse):
            return _rejected("out-of-view", "no grid inside the image, blobs cut by its border")
        return _rejected("no-dots", "no round dots a pitch apart of one size")
    dot_px, voters = scale[0] * f, scale[1] * f
    origin_px = dot_px * layout.origin_diameter_um / layout.dot_diameter_um
    pitch_px = dot_px * layout.pitch_um / layout.dot_diameter_um
    # Only the part of the image a grid through the voting dots can reach is searched.
    reach = (np.hypot(layout.n_x - 1, layout.n_y - 1) + 1.5) * pitch_px
    x0, y0 = np.maximum(np.floor(voters.min(axis=0) - reach).astype(int), 0)
    x1, y1 = np.minimum(np.ceil(voters.max(axis=0) + reach).astype(int) + 1, (w, h))
    area = np.pi / 4 * np.array([0.3 * dot_px**2, 4 * origin_px**2])
    side = _odd(1.4 * origin_px + 7)
    blobs = _blobs(img[y0:y1, x0:x1], side, max(0.7, dot_px / 10), config, area, lines=True)
    blobs = [replace(b, centre=b.centre + np.array([x0, y0])) for b in blobs]
    ignored: list[IgnoredBlob] = []
    dots, origins = [], []
    split = np.sqrt(dot_px * origin_px)  # between the two sizes, on a log scale
    for k, b in enumerate(blobs):
        reason = _blob_reason(b, dot_px, origin_px, config)
        if reason is not None:
            ignored.append(_ignored(b, reason))
        elif b.diameter_px < split:
            dots.append(k)
        else:
            origins.append(k)
    nodes = np.array(dots + origins, dtype=np.int64)
    centres = np.array([blobs[k].centre for k in nodes]).reshape(-1, 2)
    is_origin = np.r_[np.zeros(len(dots), bool), np.ones(len(origins), bool)]
    fits, failures = [], []
    for cluster in _clusters(centres, pitch_px):
        if not is_origin[cluster].any():
            # The mark hidden (dust on it) or spoilt (on a jaw's edge): the missing dot and
            # the grid's extent may still place the layout.
            outcome = _interpret(centres, cluster, None, layout, pitch_px, (w, h), config)
            if outcome[0] not in (None, "out-of-view"):
                outcome = ("no-origin", cluster, None)
            (fits if outcome[0] is None else failures).append(outcome)
            continue
        for o in cluster[is_origin[cluster]]:
            outcome = _interpret(centres, cluster, o, layout, pitch_px, (w, h), config)
            (fits if outcome[0] is None else failures).append(outcome)
    used = {int(k) for _, cluster, fit in fits for k in (fit.nodes if fit else cluster)}
    if len(fits) != 1:
        ignored += [_ignored(blobs[nodes[k]], "off-lattice") for k in range(len(nodes))]
        if len(fits) > 1:
            return _rejected("ambiguous", f"{len(fits)} grids of this layout fit", ignored)
        return _rejected(*_why(failures, centres, pitch_px, (w, h), len(origins)), ignored)
    _, _, fit = fits[0]
    assert fit is not None
    ignored += [
        _ignored(blobs[nodes[k]], "off-lattice") for k in range(len(nodes)) if k not in used
    ]
    index, ids, missing = fit.index, fit.nodes, fit.missing
    found = centres[ids]

    def allowed(keep: np.ndarray) -> bool:
        return _determined(layout, index[keep], fit.marked, config)

    H, keep, gross = _robust_homography(
        index * layout.pitch_um,
        found,
        gross_px=max(0.5, 0.02 * pitch_px),
        floor_px=config.dot_noise_floor_px,
        cut_sigma=config.outlier_sigma,
        allowed=allowed,
    )
    if H is None:
        return _rejected("layout", "no homography fits the dots", ignored)
    if gross is not None:
        return _rejected(
            "layout", f"dot {tuple(index[gross[0]])} lies {gross[1]:.1f} px off the grid", ignored
        )
    ignored += [_ignored(blobs[nodes[k]], "off-lattice") for k in ids[~keep]]
    missing = np.r_[missing, index[~keep]].astype(np.int64)
    index, found = index[keep], found[keep]
    fitted = _apply_h(H, index * layout.pitch_um)
    rms = float(np.sqrt(np.mean(np.sum((fitted - found) ** 2, axis=1))))
    sigma = _origin_sigma(H, index, found, layout.pitch_um, config.dot_noise_floor_px)
    sort = np.lexsort((index[:, 0], index[:, 1]))
    return GridDetection(
        reason=None,
        detail="",
        origin_px=_apply_h(H, np.zeros((1, 2)))[0],
        dots_px=found[sort],
        index=index[sort],
        homography=H / H[2, 2],
        fit_rms_px=rms,
        ignored=tuple(ignored),
        missing=missing,
        origin_sigma_px=sigma,
    )


def _rejected(
    reason: GridReason, detail: str, ignored: list[IgnoredBlob] | None = None
) -> GridDetection:
    return GridDetection(
        reason=reason,
        detail=detail,
        origin_px=np.full(2, np.nan),
        dots_px=np.zeros((0, 2)),
        index=np.zeros((0, 2), dtype=np.int64),
        homography=np.full((3, 3), np.nan),
        fit_rms_px=float("nan"),
        ignored=tuple(ignored or ()),
    )


def _ignored(blob: _Blob, reason: BlobReason) -> IgnoredBlob:
    u, v = (round(float(x), 2) for x in blob.centre)
    return IgnoredBlob((u, v), round(blob.diameter_px, 2), reason)


def _odd(size: float) -> int:
    n = round(size)
    return n + 1 - n % 2


def _blobs(
    img: np.ndarray,
    side_px: int,
    smooth_px: float,
    config: DetectorConfig,
    area_px: np.ndarray | None = None,
    *,
    lines: bool,
) -> list[_Blob]:
    """Bright blobs standing out of their local surround, measured at half their contrast.

    The surround is what lies behind each pixel of the median-filtered image once blobs
    narrower than ``side_px`` in every direction are taken away (`_behind`; with ``lines``
    False, only its square opening: enough for the first look, which only sizes the dots it
    finds round), lifted by the median of what it leaves in each square block (an estimate
    of noise sits below its mean, more on a bright, noisier jaw than on the dark background). A
    blob is where the contrast, smoothed by ``smooth_px``, exceeds ``threshold_sigma`` times
    the block's own noise (its median absolute deviation), and at least ``min_threshold_dn``.
    Blobs whose area lies outside ``area_px`` (smallest, largest) are only sized, not measured.
    """
    # A 5x5 median first: it keeps the jaw's edges where they are and takes most of the
    # noise out of the opening, whose bias grows with the noise (shot noise on a jaw).
    # In 8 bits: OpenCV's morphology is several times faster on bytes than on floats.
    img8 = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    median = cv2.medianBlur(img8, 5)
    square = cv2.getStructuringElement(cv2.MORPH_RECT, (side_px, side_px))
    opened = cv2.morphologyEx(median, cv2.MORPH_OPEN, square).astype(np.float32)
    if lines:
        opened = _behind(img, median, opened, side_px)
    lift, _ = _block_stats(img - opened, side_px)
    surround = opened + lift
    smoothed = cv2.GaussianBlur(img - surround, (0, 0), smooth_px)
    _, spread = _block_stats(smoothed, side_px)
    threshold = np.maximum(config.threshold_sigma * spread, np.float32(config.min_threshold_dn))
    mask = (smoothed > threshold).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    h, w = img.shape
    blobs = []
    for k in range(1, n):
        a = stats[k, cv2.CC_STAT_AREA]
        if a < 5:
            continue
        x, y = stats[k, cv2.CC_STAT_LEFT], stats[k, cv2.CC_STAT_TOP]
        bw, bh = stats[k, cv2.CC_STAT_WIDTH], stats[k, cv2.CC_STAT_HEIGHT]
        border = x == 0 or y == 0 or x + bw == w or y + bh == h
        if area_px is not None and not area_px[0] <= a <= area_px[1]:
            centre = np.array([x + bw / 2, y + bh / 2], dtype=np.float64)
            blobs.append(_Blob(centre, float(2 * np.sqrt(a / np.pi)), 0.0, 0.0, 0.0, border))
            continue
        pad = max(8, int(0.5 * max(bw, bh)))
        x0, y0 = max(x - pad, 0), max(y - pad, 0)
        x1, y1 = min(x + bw + pad, w), min(y + bh + pad, h)
        window = np.s_[y0:y1, x0:x1]
        own = labels[window] == k
        free = labels[window] == 0
        blobs.append(
            _measure(img[window], surround[window], smoothed[window], own, free, (x0, y0), border)
        )
    return blobs


#: Largest distance (px) of a segment's end from a straight ridge it follows at the worst
#: angle between two of `_behind`'s directions.
LINE_STRAY_PX = 2.0

#: How far (in the image's noise, per block) the segment estimate of `_behind` must stand
#: above the square opening before it is taken as a line's level. Measured on harsh rendered
#: images (4.5-5.9 DN of noise): where no line is, the segment estimate lies 0.4 sigma above
#: the opening in the median pixel and below 0.67 sigma in 99 % of pixels; the holder's
#: glint (20-50 DN) stands 4-10 sigma clear. Three sigma leaves the noise to the opening
#: with a wide margin; a faint line below it fuses with a dot or two at worst, which the
#: layout's hidden dots absorb. (1 sigma recovered a few more dots and gave matrices as
#: good within the bench's scatter, docs/benchmarks.md, issue 16.)
LINE_MARGIN_SIGMA = 3.0


def _behind(img: np.ndarray, median8: np.ndarray, opened: np.ndarray, length_px: int) -> np.ndarray:
    """What lies behind each pixel once the compact bright blobs (dots) are taken away.

    ``opened`` is the grey opening of ``median8`` (the median-filtered ``img``, bytes) by a
    ``length_px`` square, which keeps every bright structure wider than that (a jaw, its
    edges, a gradient) but removes thin elongated ones (a glint line, a jaw's bright rim)
    with the dots, so that a row of dots on a glint fused with it into one long blob. For
    those, the largest over directions of the smallest value along a ``length_px`` segment
    centred on the pixel: the segment reaches beyond a dot on both sides (``length_px``
    exceeds the mark's blurred diameter), so on a dot lying on a line it finds the line's
    level behind the dot along the line, and on a dot straddling a jaw's edge the level
    along the edge at the pixel's own offset. An opening by segments would not do: a segment
    need only contain the pixel, so from a dot's dark side it could run through the dot onto
    the jaw and take the jaw's level. Directions are spaced so that a segment at the worst
    angle to a ridge strays at most `LINE_STRAY_PX` from it at its ends.

    The segment estimate is taken only where it stands `LINE_MARGIN_SIGMA` times the
    block's noise above the opening (a line is there); elsewhere the opening is kept. A
    maximum over directions of minima rides on the noise: taken everywhere (as the larger
    of the two), it sat a noisy fraction of a sigma above the opening under every dot and
    shifted the grid origins of harsh sequences by up to 0.02 px in common, enough to carry
    camera matrices past 0.05 px (docs/benchmarks.md, issue 16, session 6).
    """
    half = (length_px - 1) / 2
    n = max(4, int(np.ceil(np.pi / (2 * np.arcsin(min(1.0, LINE_STRAY_PX / half))))))
    along = np.zeros_like(median8)
    for theta in np.arange(n) * np.pi / n:
        kernel = np.zeros((length_px, length_px), np.uint8)
        du, dv = half * np.cos(theta), half * np.sin(theta)
        # Ends symmetric about the centre pixel, so the segment is centred on it.
        a = (round(half + du), round(half + dv))
        b = (2 * round(half) - a[0], 2 * round(half) - a[1])
        cv2.line(kernel, a, b, 1, 1)
        np.maximum(along, cv2.erode(median8, kernel), out=along)
    _, noise = _block_stats(img - opened, length_px)
    line = along.astype(np.float32)
    return np.where(line - opened > LINE_MARGIN_SIGMA * noise, line, opened)


def _block_stats(values: np.ndarray, block_px: int) -> tuple[np.ndarray, np.ndarray]:
    """Median and robust spread (1.4826 MAD) of each square block, interpolated, (H, W) each."""
    h, w = values.shape
    gh, gw = -(-h // block_px), -(-w // block_px)
    padded = cv2.copyMakeBorder(
        values, 0, gh * block_px - h, 0, gw * block_px - w, cv2.BORDER_REFLECT
    )
    step = max(1, block_px // 24)  # a few hundred samples per block are plenty
    cells = padded.reshape(gh, block_px, gw, block_px)[:, ::step, :, ::step]
    cells = cells.transpose(0, 2, 1, 3).reshape(gh, gw, -1)
    median = np.median(cells, axis=-1)
    spread = 1.4826 * np.median(np.abs(cells - median[..., None]), axis=-1)

    def full(grid: np.ndarray) -> np.ndarray:
        big = cv2.resize(
            grid.astype(np.float32),
            (gw * block_px, gh * block_px),
            interpolation=cv2.INTER_LINEAR,
        )
        return big[:h, :w]

    return full(median), full(spread)


def _measure(
    image: np.ndarray,
    surround: np.ndarray,
    smoothed: np.ndarray,
    own: np.ndarray,
    free: np.ndarray,
    corner: tuple[int, int],
    border: bool,
) -> _Blob:
    """Centroid (of the dot's coverage), size and shape (smoothed contrast) of one blob.

    ``image`` and ``surround`` are the blob's window of the image and its local surround,
    ``smoothed`` the smoothed contrast there, ``own`` the blob's pixels and ``free`` those of
    no blob. The surround is corrected by a plane fitted to the contrast of a ring of free
    pixels around the blob: an opening flattens a jaw's texture and gradients a little.

    A dot lies in front of the jaw it is glued to: a pixel shows ``c * top + (1 - c) *
    surround`` for the share ``c`` the dot covers, so ``c`` is the contrast over the dot top's
    own contrast. Weighting by ``c`` rather than the contrast keeps a dot half on a bright jaw
    centred; on a flat surround the two weights are proportional.
    """
    ring = free & (cv2.dilate(own.astype(np.uint8), np.ones((15, 15), np.uint8)) > 0)
    ring &= cv2.dilate(own.astype(np.uint8), np.ones((7, 7), np.uint8)) == 0
    surround = surround + _ring_plane(image - surround, ring)
    window = image - surround
    peak = float(np.percentile(smoothed[own], 90))
    half = own & (smoothed > 0.5 * peak)
    if half.sum() < 3:
        half = own
    # A dot touching a fainter structure (the sliver of a jaw's corner the opening cannot
    # follow) is one blob at the threshold but not at half its contrast: keep the largest part.
    n, parts, stats, _ = cv2.connectedComponentsWithStats(half.astype(np.uint8), connectivity=8)
    if n > 2:
        half = parts == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    area = float(half.sum())
    half_u8 = half.astype(np.uint8)
    contours, _ = cv2.findContours(half_u8, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    contour = max(contours, key=len)
    # Contour points are boundary pixel centres: the edge lies half a pixel further out.
    _, radius = cv2.minEnclosingCircle(contour)
    hull = cv2.contourArea(cv2.convexHull(contour))
    hull_area = hull + 0.5 * cv2.arcLength(cv2.convexHull(contour), True) + np.pi / 4
    m = cv2.moments(half_u8, binaryImage=True)
    mu = np.array([[m["mu20"], m["mu11"]], [m["mu11"], m["mu02"]]]) / max(m["m00"], 1.0)
    ev = np.linalg.eigvalsh(mu)
    # Widen the half-contrast blob by three pixels so the faint blurred rim still weighs in;
    # a centroid of only the thresholded pixels is biased by the noisy cut.
    grown = cv2.dilate(half.astype(np.uint8), np.ones((7, 7), np.uint8)) > 0
    top = float(np.percentile(image[half], 90))
    depth = np.maximum(top - surround, 0.25 * float(np.max(top - surround)))
    weights = np.where(grown, np.clip(window / depth, 0.0, None), 0.0).astype(np.float64)
    vv, uu = np.mgrid[0 : window.shape[0], 0 : window.shape[1]]
    total = weights.sum()
    centre = np.array(
        [(weights * uu).sum() / total + corner[0], (weights * vv).sum() / total + corner[1]]
    )
    return _Blob(
        centre=centre,
        diameter_px=float(2 * np.sqrt(area / np.pi)),
        fill=float(area / (np.pi * (radius + 0.5) ** 2)),
        convexity=float(min(area / hull_area, 1.0)),
        axis_ratio=float(np.sqrt(max(ev[0], 0.0) / ev[1])) if ev[1] > 0 else 0.0,
        border=bool(border),
    )


def _ring_plane(contrast: np.ndarray, ring: np.ndarray) -> np.ndarray | float:
    """The plane through the contrast of the ring's pixels (outliers left out), or 0."""
    vv, uu = np.nonzero(ring)
    if len(uu) < 12:
        return 0.0
    values = contrast[vv, uu].astype(np.float64)
    design = np.c_[np.ones(len(uu)), uu, vv]
    keep = np.ones(len(uu), bool)
    coef = np.zeros(3)
    for _ in range(3):
        coef = np.linalg.lstsq(design[keep], values[keep], rcond=None)[0]
        resid = values - design @ coef
        spread = 1.4826 * np.median(np.abs(resid[keep])) + 1e-6
        keep = np.abs(resid) <= 3 * spread
        if keep.sum() < 12:
            return 0.0
    h, w = contrast.shape
    yy, xx = np.mgrid[0:h, 0:w]
    return (coef[0] + coef[1] * xx + coef[2] * yy).astype(np.float32)


def _is_round(b: _Blob, config: DetectorConfig) -> bool:
    return (
        b.fill >= config.min_fill
        and b.convexity >= config.min_convexity
        and b.axis_ratio >= config.min_axis_ratio
    )


def _blob_reason(
    b: _Blob, dot_px: float, origin_px: float, config: DetectorConfig
) -> BlobReason | None:
    """Why a blob cannot be a dot or the origin mark, or None when it can."""
    if b.border:
        return "border"
    tol = config.size_tolerance
    if not any(abs(b.diameter_px / d - 1) <= tol for d in (dot_px, origin_px)):
        return "size"
    if not _is_round(b, config):
        return "shape"
    return None


def _dot_diameter(
    blobs: list[_Blob], layout: GridLayout, config: DetectorConfig
) -> tuple[float, np.ndarray] | None:
    """The dots' diameter in pixels: round blobs of one size, a pitch of them apart.

    A grid dot has neighbours ``pitch_um / dot_diameter_um`` of its diameters away, of its own
    size; blobs with two such neighbours vote with their diameter (one, if none has two).
    Returns the diameter and the (N, 2) centres of the blobs that voted.
    """
    round_ = [b for b in blobs if not b.border and _is_round(b, config)]
    if len(round_) < 2:
        return None
    d = np.array([b.diameter_px for b in round_])
    c = np.array([b.centre for b in round_])
    ratio = layout.pitch_um / layout.dot_diameter_um
    dist = np.linalg.norm(c[None] - c[:, None], axis=2)
    mean_d = (d[None] + d[:, None]) / 2
    same = np.abs(np.log(d[None] / d[:, None])) < np.log(1 + config.size_tolerance)
    spaced = (dist > 0.7 * ratio * mean_d) & (dist < 1.35 * ratio * mean_d)
    votes = (same & spaced).sum(axis=1)
    for need in (2, 1):
        if np.any(votes >= need):
            return float(np.median(d[votes >= need])), c[votes >= 1]
    return None


def _clusters(centres: np.ndarray, pitch_px: float) -> list[np.ndarray]:
    """Groups of candidates linked by steps of about one pitch (connected components)."""
    n = len(centres)
    if n == 0:
        return []
    dist = np.linalg.norm(centres[None] - centres[:, None], axis=2)
    link = (dist > 0.7 * pitch_px) & (dist < 1.35 * pitch_px)
    group = np.arange(n)
    changed = True
    while changed:
        # Label propagation: each node takes the smallest label among its neighbours.
        nxt = np.minimum(group, np.where(link, group[None, :], n).min(axis=1))
        changed = bool(np.any(nxt != group))
        group = nxt[nxt]
    return [np.flatnonzero(group == g) for g in np.unique(group)]


@dataclass(frozen=True)
class _Fit:
    nodes: np.ndarray  # candidate numbers of the dots used, in `index` order
    index: np.ndarray  # (K, 2) their layout indices
    missing: np.ndarray  # (M, 2) layout indices not seen
    marked: bool  # read from the origin mark (else from the left-out dot and the extent)


def _interpret(
    centres: np.ndarray,
    cluster: np.ndarray,
    origin: int | None,
    layout: GridLayout,
    pitch_px: float,
    size: tuple[int, int],
    config: DetectorConfig,
) -> tuple[GridReason | None, np.ndarray, _Fit | None]:
    """Read a cluster as the layout: (reason, cluster, fit).

    With ``origin``, that candidate is the mark at (0, 0), and a reading is one of the eight
    turns and mirrors of the lattice about it. Without one (the mark hidden or spoilt), the
    seen dots must span every row and column of the layout, which places the lattice (its
    extent), and no seen dot may sit at (0, 0) or at the left-out (1, 0): the left-out dot
    beside the empty origin node then tells the turns apart. The mirror image of a 3-wide
    layout keeps (1, 0) left out, but puts the dot (2, 0) on the origin node, so it is
    refused too unless that dot is hidden as well (then the reading is a tie: rejected).
    """
    if origin is None:
        # Start the lattice from the candidate with the most neighbours a pitch away: a
        # speck linked to the grid by one step must not be its reference.
        dist = np.linalg.norm(centres[cluster][None] - centres[cluster][:, None], axis=2)
        steps = ((dist > 0.7 * pitch_px) & (dist < 1.35 * pitch_px)).sum(axis=1)
        members = cluster[np.argsort(-steps, kind="stable")]
    else:
        members = np.r_[origin, cluster[cluster != origin]]
    lattice = _lattice_index(centres[members], pitch_px)
    if lattice is None:
        return "layout", cluster, None
    index, affine, keep = lattice
    members = members[keep]
    want = {tuple(c) for c in layout.index}
    extent = (layout.n_x - 1, layout.n_y - 1)
    margin = 0.5 * pitch_px * layout.origin_diameter_um / layout.pitch_um
    lo, hi = margin, np.array(size) - 1 - margin
    fitting, reasons = [], set()
    for M in _SIGNED_PERMUTATIONS:
        mapped = index @ M.T
        shift = np.zeros(2, dtype=np.int64)
        if origin is None:
            if tuple(np.ptp(mapped, axis=0)) != extent:
                continue
            shift = mapped.min(axis=0)
            mapped = mapped - shift
            if any(tuple(c) == (0, 0) for c in mapped):
                continue
        hit = np.array([tuple(c) in want for c in mapped])
        if any(tuple(c) == MISSING_INDEX for c in mapped) or (~hit).sum() > 1:
            continue
        seen = {tuple(c) for c in mapped[hit]}
        absent = np.array([c for c in layout.index if tuple(c) not in seen]).reshape(-1, 2)
        # Express the absent dots in the detected lattice (M is orthogonal: inverse = M.T).
        px = np.c_[(absent + shift) @ M, np.ones(len(absent))] @ affine.T
        if np.any(px < lo) or np.any(px > hi):
            reasons.add("out-of-view")
        elif not _determined(layout, mapped[hit], origin is not None, config):
            reasons.add("layout")
        else:
            fitting.append((len(absent), M, hit, absent, mapped))
    if not fitting:
        return ("out-of-view" if "out-of-view" in reasons else "layout"), cluster, None
    # The reading with the fewest absent dots; a tie between two readings is no reading.
    fitting.sort(key=lambda f: f[0])
    if len(fitting) > 1 and fitting[1][0] == fitting[0][0]:
        return "ambiguous", cluster, None
    _, M, hit, absent, mapped = fitting[0]
    return (
        None,
        cluster,
        _Fit(members[hit], mapped[hit], absent.astype(np.int64), origin is not None),
    )


#: Fewest dots of a grid with more than ``max_missing_dots`` hidden: 8 dots leave the
#: homography's 8 parameters as many residual degrees of freedom (2 x 8 - 8), so the dots'
#: scatter the outlier test and the origin's weight rest on is measured within about a
#: quarter (1 / sqrt(2 x 8)), and every dot is still tested against 7 others.
MIN_DETERMINING_DOTS = 8


def _determined(layout: GridLayout, seen: np.ndarray, marked: bool, config: DetectorConfig) -> bool:
    """Whether the dots ``seen`` (K, 2 indices) still determine the grid, its reading and fit.

    Up to ``max_missing_dots`` may always be absent. Beyond that, what the grid's use needs:
    the reading unique and fixed by dots seen, and a fit that can check itself. The reading:
    with the origin mark read (``marked``), the mark fixes (0, 0) and the left-out dot and
    the dots seen the turn, whatever else is hidden, and a second reading fitting as well
    is refused as a tie (`_interpret`); without it, the dots seen must hold every row and
    column of the layout, since only their extent places the lattice. The fit: at least
    `MIN_DETERMINING_DOTS` dots. How well the origin is then known is not a reason to
    reject: its standard error (`_origin_sigma`, from the dots' scatter and where they lie)
    weighs it in the camera matrix, so a grid with fewer dots counts less.
    """
    if len(layout.index) - len(seen) <= config.max_missing_dots:
        return True
    if len(seen) < MIN_DETERMINING_DOTS:
        return False
    if marked:
        return True
    return len(np.unique(seen[:, 0])) == layout.n_x and len(np.unique(seen[:, 1])) == layout.n_y


def _robust_homography(
    grid_um: np.ndarray,
    found: np.ndarray,
    *,
    gross_px: float,
    floor_px: float,
    cut_sigma: float,
    allowed: Callable[[np.ndarray], bool],
) -> tuple[np.ndarray | None, np.ndarray, tuple[int, float] | None]:
    """The grid's homography fitted to its dots, with the dots lying off it left out.

    Each dot is tested against the homography of all the other kept dots (leave one out),
    so a biased dot cannot hide by pulling the fit towards itself. The image's own dot-centre
    scatter sigma (per axis) is measured robustly from those residuals (the median squared
    residual of a 2D Gaussian is 2 ln 2 sigma^2), never below ``floor_px``; the worst dot is
    left out while it lies more than ``cut_sigma`` sigma off, and ``allowed(keep)`` says the
    layout may lose it. That catches the dots a speck of dust or a jaw's edge ramp under
    the dot pulls by a fraction of a pixel, the same way in every image of a gripper (the jaw
    is glued to the grid), which the camera matrix would otherwise take as a shift.

    A dot more than ``gross_px`` off that the layout cannot lose is no dot of this grid: the
    third value gives its row and distance, and the caller rejects the image. The origin mark
    is tested like any dot: a mark merged with a speck still sits on its node (within 0.3
    pitch, `_lattice_index`), so the reading it gave holds while its centre is left out.

    Parameters
    ----------
    grid_um : (K, 2) grid-plane positions of the dots, µm.
    found : (K, 2) their detected centres, px.

    Returns
    -------
    The (3, 3) homography (None when none fits), the (K,) mask of the dots kept, and the
    gross outlier (row, px) or None.
    """
    keep = np.ones(len(found), bool)
    while True:
        H = _homography(grid_um[keep], found[keep])
        if H is None:
            return None, keep, None
        rows = np.flatnonzero(keep)
        off = np.zeros(len(rows))
        for n, k in enumerate(rows):
            others = rows[rows != k]
            Hk = _homography(grid_um[others], found[others])
            if Hk is None:
                return H, keep, None
            off[n] = np.linalg.norm(_apply_h(Hk, grid_um[k : k + 1])[0] - found[k])
        sigma = max(floor_px, float(np.sqrt(np.median(off**2) / (2 * np.log(2)))))
        worst = int(np.argmax(off))
        k = int(rows[worst])
        if off[worst] <= min(cut_sigma * sigma, gross_px):
            return H, keep, None
        trial = keep.copy()
        trial[k] = False
        if not allowed(trial):
            return H, keep, (k, float(off[worst])) if off[worst] > gross_px else None
        keep = trial


def _origin_sigma(
    H: np.ndarray, index: np.ndarray, found: np.ndarray, pitch_um: float, floor_px: float
) -> float:
    """Standard error (per axis) of the image of grid point (0, 0) under the fitted homography.

    The dots' scatter about the homography, sigma^2 = sum r^2 / (2K - 8) (never below
    ``floor_px``), propagated through the least-squares fit: cov = sigma^2 J0 (J^T J)^-1 J0^T,
    with J the (2K, 8) derivatives of the dots' images with respect to the homography's
    entries and J0 that of the origin. It grows with the scatter and with the origin's distance
    from the dots used (the mark hidden: the origin is extrapolated to the lattice's corner).
    """
    c = found.mean(axis=0)
    shift = np.array([[1.0, 0.0, -c[0]], [0.0, 1.0, -c[1]], [0.0, 0.0, 1.0]])
    Hn = shift @ H @ np.diag([pitch_um, pitch_um, 1.0])  # grid indices -> centred pixels
    Hn = Hn / Hn[2, 2]

    def jacobian(q: np.ndarray) -> np.ndarray:
        x, y = q[:, 0], q[:, 1]
        w = Hn[2, 0] * x + Hn[2, 1] * y + 1.0
        u = (Hn[0, 0] * x + Hn[0, 1] * y + Hn[0, 2]) / w
        v = (Hn[1, 0] * x + Hn[1, 1] * y + Hn[1, 2]) / w
        zero, one = np.zeros_like(x), np.ones_like(x)
        du = np.stack([x, y, one, zero, zero, zero, -u * x, -u * y], axis=1) / w[:, None]
        dv = np.stack([zero, zero, zero, x, y, one, -v * x, -v * y], axis=1) / w[:, None]
        return np.stack([du, dv], axis=1).reshape(-1, 8)

    q = index.astype(np.float64)
    J, J0 = jacobian(q), jacobian(np.zeros((1, 2)))
    r = _apply_h(H, index * pitch_um) - found
    s2 = max(float(np.sum(r**2)) / max(2 * len(found) - 8, 1), floor_px**2)
    cov = s2 * J0 @ np.linalg.pinv(J.T @ J) @ J0.T
    return float(np.sqrt(np.trace(cov) / 2))


def _homography(grid_um: np.ndarray, found: np.ndarray) -> np.ndarray | None:
    """Least-squares homography grid plane -> pixels (at least five dots), or None."""
    if len(found) < 5:
        return None
    H, _ = cv2.findHomography(grid_um, found, 0)
    return H


def _why(
    failures: list[tuple[GridReason | None, np.ndarray, _Fit | None]],
    centres: np.ndarray,
    pitch_px: float,
    size: tuple[int, int],
    n_origins: int,
) -> tuple[GridReason, str]:
    """The reason to report when no cluster reads as the layout: the largest cluster's."""
    if not failures:
        return "no-dots", "no dot of the grid's size and shape"
    reason, cluster, _ = max(failures, key=lambda f: len(f[1]))
    if reason == "no-origin" and _near_border(centres[cluster], pitch_px, size):
        return "out-of-view", "no origin mark, and the dots reach the border"
    detail = {
        "no-origin": "no dot of the origin mark's size and shape among the grid's dots",
        "out-of-view": "part of the grid lies outside the image",
        "ambiguous": "the dots fit the layout in two orientations",
        "layout": f"the {len(cluster)} dots found do not form the layout",
    }[reason or "layout"]
    if reason == "no-origin" and n_origins == 0:
        detail = "no dot is large enough to be the origin mark"
    return reason or "layout", detail


def _near_border(centres: np.ndarray, pitch_px: float, size: tuple[int, int]) -> bool:
    """Whether a dot lies within 1.5 lattice pitches of the image border."""
    reach = 1.5 * pitch_px
    return bool(np.any(centres < reach) or np.any(centres > np.array(size) - 1 - reach))


def _lattice_index(
    centres: np.ndarray, pitch_px: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Integer lattice coordinates of dots relative to the first one (the origin mark).

    Returns the indices of the dots kept (those within 0.3 pitch of a lattice node; the rest
    lie off the lattice), the (2, 3) affine fit of the lattice, and the mask of dots kept.
    """
    if len(centres) < 3:
        return None
    diff = centres[None, :, :] - centres[:, None, :]
    dist = np.linalg.norm(diff, axis=2)
    near = (dist > 0.7 * pitch_px) & (dist < 1.35 * pitch_px)
    vectors = diff[near]
    if len(vectors) < 2:
        return None
    # The first axis: the step direction most steps agree with (modulo a half turn).
    unit = vectors / np.linalg.norm(vectors, axis=1, keepdims=True)
    agree = np.abs(unit @ unit.T) > np.cos(np.deg2rad(25))
    ref = unit[int(np.argmax(agree.sum(axis=1)))]
    vectors = np.where((vectors @ ref)[:, None] < 0, -vectors, vectors)
    unit = vectors / np.linalg.norm(vectors, axis=1, keepdims=True)
    first = unit @ ref > np.cos(np.deg2rad(25))
    perp = np.array([-ref[1], ref[0]])
    side = np.abs(unit @ perp) > np.cos(np.deg2rad(25))
    a = vectors[first].mean(axis=0)
    if side.any():
        second = vectors[side]
        b = np.where((second @ perp)[:, None] < 0, -second, second).mean(axis=0)
    else:
        # A single row of dots (the rest hidden): assume the square lattice's other axis.
        b = np.linalg.norm(a) * perp
    affine = np.c_[np.stack([a, b], axis=1), centres[0]]
    keep = np.ones(len(centres), bool)
    index = np.zeros((len(centres), 2), dtype=np.int64)
    for _ in range(3):
        coords = np.linalg.solve(affine[:, :2], (centres - affine[:, 2]).T).T
        index = np.rint(coords).astype(np.int64)
        off = np.max(np.abs(coords - index), axis=1)
        keep = off <= 0.3
        # Two candidates on one node (a round speck beside a dot): the nearer is the dot.
        order = np.lexsort((off, index[:, 1], index[:, 0]))
        node = index[order]
        later = np.r_[False, np.all(node[1:] == node[:-1], axis=1)]
        keep[order[later]] = False
        if not keep[0] or keep.sum() < 3:
            return None
        if np.ptp(index[keep, 0]) == 0 or np.ptp(index[keep, 1]) == 0:
            break
        design = np.c_[index[keep], np.ones(int(keep.sum()))]
        affine = np.linalg.lstsq(design, centres[keep], rcond=None)[0].T  # (2, 3)
    # Shift the indices so the first dot (the origin mark) is (0, 0), and the fit with them.
    affine[:, 2] += affine[:, :2] @ index[0]
    return index[keep] - index[0], affine, keep


_SIGNED_PERMUTATIONS = [
    np.array(m, dtype=np.int64) * np.array(s, dtype=np.int64)[:, None]
    for m in ([[1, 0], [0, 1]], [[0, 1], [1, 0]])
    for s in itertools.product((1, -1), repeat=2)
]


def _apply_h(H: np.ndarray, xy: np.ndarray) -> np.ndarray:
    m = np.c_[xy, np.ones(len(xy))] @ H.T
    return m[:, :2] / m[:, 2:3]
