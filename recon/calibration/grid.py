"""Dot-grid detection: sub-pixel dot centres, the marked origin and the grid's orientation.

A grid is ``n_x`` by ``n_y`` dots at ``pitch_um``; dot ``(i, j)`` sits at ``(i, j) * pitch_um``
in the grid's own plane. The origin dot ``(0, 0)`` is larger than the others and the dot
``(1, 0)`` is left out, which fixes the origin and both axes (no symmetry of the lattice maps
that pattern onto itself), whatever the layout and however the grid is turned in the image.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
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

    threshold_sigma: float = 8.0
    """Dot threshold above the background, in background noise standard deviations."""
    min_threshold_dn: float = 12.0
    """Smallest dot threshold above the background, grey levels (DN)."""
    origin_area_ratio: float = 1.8
    """A dot this many times the median dot area is the origin mark."""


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

    @property
    def found(self) -> bool:
        """Whether the grid was found."""
        return self.reason is None


def detect_grid(
    image: np.ndarray, layout: GridLayout, *, config: DetectorConfig | None = None
) -> GridDetection:
    """Find the dot grid of ``layout`` in a greyscale image (bright dots on a dark background).

    Dot centres are background-subtracted intensity-weighted centroids; the origin pixel is the
    image of grid point (0, 0) under the homography fitted to all dots, which averages the
    centroid noise of every dot. The grid is rejected, with a reason, when no dot is found, a
    dot touches the border or the layout reaches out of view, the origin mark is missing or
    repeated, or the dots do not form exactly this layout.

    Parameters
    ----------
    image : (H, W) greyscale image.
    layout : the grid to look for.
    config : detector settings.

    Returns
    -------
    GridDetection, with ``reason`` None when the grid was found.
    """
    config = config or DetectorConfig()
    img = np.asarray(image)
    if img.ndim != 2:
        raise ValueError(f"expected a greyscale (H, W) image, got shape {img.shape}")
    sample = img[::4, ::4].astype(np.float32)
    background = float(np.median(sample))
    noise = 1.4826 * float(np.median(np.abs(sample - background)))
    threshold = background + max(config.threshold_sigma * noise, config.min_threshold_dn)
    mask = (img > threshold).astype(np.uint8)
    _, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    areas = stats[1:, cv2.CC_STAT_AREA]
    candidates = np.flatnonzero(areas >= 5) + 1
    if candidates.size == 0:
        return _rejected("no-dots", "no bright dots above the threshold")
    h, w = img.shape
    # Checked before the size filter: the sliver of a dot cut by the border is small.
    x0, y0 = stats[candidates, cv2.CC_STAT_LEFT], stats[candidates, cv2.CC_STAT_TOP]
    x1 = x0 + stats[candidates, cv2.CC_STAT_WIDTH]
    y1 = y0 + stats[candidates, cv2.CC_STAT_HEIGHT]
    if np.any((x0 == 0) | (y0 == 0) | (x1 == w) | (y1 == h)):
        return _rejected("out-of-view", "a dot touches the image border")
    keep = candidates[areas[candidates - 1] >= 0.15 * np.median(areas[candidates - 1])]
    centres = np.array([_centroid(img, labels, stats, k, background) for k in keep])
    dot_areas = areas[keep - 1].astype(np.float64)
    big = np.flatnonzero(dot_areas > config.origin_area_ratio * np.median(dot_areas))
    if big.size == 0:
        if _near_border(centres, (w, h)):
            return _rejected("out-of-view", "no origin mark, and the grid reaches the border")
        return _rejected("no-origin", "no dot is large enough to be the origin mark")
    if big.size > 1:
        return _rejected("ambiguous", f"{big.size} origin marks")
    if len(centres) > len(layout.index):
        return _rejected("ambiguous", f"{len(centres)} dots, the layout has {len(layout.index)}")
    order = np.r_[big, np.delete(np.arange(len(centres)), big)]
    centres = centres[order]
    lattice = _lattice_index(centres)
    if lattice is None:
        return _rejected("layout", "the dots do not form a square lattice")
    index, affine = lattice
    match = _match_layout(index, layout)
    if match is None:
        if _reaches_out_of_view(index, affine, layout, (w, h)):
            return _rejected("out-of-view", "part of the grid lies outside the image")
        return _rejected("layout", f"the dot pattern is not a {layout.n_x}x{layout.n_y} grid")
    index = index @ match.T
    H, _ = cv2.findHomography(index * layout.pitch_um, centres, 0)
    if H is None:
        return _rejected("layout", "no homography fits the dots")
    fitted = _apply_h(H, index * layout.pitch_um)
    rms = float(np.sqrt(np.mean(np.sum((fitted - centres) ** 2, axis=1))))
    sort = np.lexsort((index[:, 0], index[:, 1]))
    return GridDetection(
        reason=None,
        detail="",
        origin_px=_apply_h(H, np.zeros((1, 2)))[0],
        dots_px=centres[sort],
        index=index[sort],
        homography=H / H[2, 2],
        fit_rms_px=rms,
    )


def _rejected(reason: GridReason, detail: str) -> GridDetection:
    return GridDetection(
        reason=reason,
        detail=detail,
        origin_px=np.full(2, np.nan),
        dots_px=np.zeros((0, 2)),
        index=np.zeros((0, 2), dtype=np.int64),
        homography=np.full((3, 3), np.nan),
        fit_rms_px=float("nan"),
    )


def _centroid(
    img: np.ndarray, labels: np.ndarray, stats: np.ndarray, k: int, background: float
) -> np.ndarray:
    # Widen the blob by two pixels so the faint blurred rim, cut off by the threshold, still
    # weighs in; a centroid of only the thresholded pixels is biased by the noisy cut.
    x, y = stats[k, cv2.CC_STAT_LEFT] - 3, stats[k, cv2.CC_STAT_TOP] - 3
    x, y = max(x, 0), max(y, 0)
    xe = min(stats[k, cv2.CC_STAT_LEFT] + stats[k, cv2.CC_STAT_WIDTH] + 3, img.shape[1])
    ye = min(stats[k, cv2.CC_STAT_TOP] + stats[k, cv2.CC_STAT_HEIGHT] + 3, img.shape[0])
    window = img[y:ye, x:xe].astype(np.float64) - background
    own = cv2.dilate((labels[y:ye, x:xe] == k).astype(np.uint8), np.ones((5, 5), np.uint8))
    weights = np.where(own > 0, np.clip(window, 0.0, None), 0.0)
    vv, uu = np.mgrid[y:ye, x:xe]
    total = weights.sum()
    return np.array([(weights * uu).sum() / total, (weights * vv).sum() / total])


def _near_border(centres: np.ndarray, size: tuple[int, int]) -> bool:
    """Whether a dot lies within 1.5 lattice pitches of the image border."""
    if len(centres) < 2:
        return False
    dist = np.linalg.norm(centres[None] - centres[:, None], axis=2)
    np.fill_diagonal(dist, np.inf)
    reach = 1.5 * float(np.median(dist.min(axis=1)))
    return bool(np.any(centres < reach) or np.any(centres > np.array(size) - 1 - reach))


def _lattice_index(centres: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Integer lattice coordinates of the dots relative to the first one, and the affine fit."""
    if len(centres) < 3:
        return None
    diff = centres[None, :, :] - centres[:, None, :]
    dist = np.linalg.norm(diff, axis=2)
    np.fill_diagonal(dist, np.inf)
    pitch = float(np.median(dist.min(axis=1)))
    near = (dist > 0.7 * pitch) & (dist < 1.4 * pitch)
    vectors = diff[near]
    if len(vectors) < 2:
        return None
    ref = vectors[0] / np.linalg.norm(vectors[0])
    vectors = np.where((vectors @ ref)[:, None] < 0, -vectors, vectors)
    unit = vectors / np.linalg.norm(vectors, axis=1, keepdims=True)
    first = unit @ ref > np.cos(np.deg2rad(25))
    perp = np.array([-ref[1], ref[0]])
    side = np.abs(unit @ perp) > np.cos(np.deg2rad(25))
    if not first.any():
        return None
    a = vectors[first].mean(axis=0)
    if side.any():
        second = vectors[side]
        b = np.where((second @ perp)[:, None] < 0, -second, second).mean(axis=0)
    else:
        # A single row of dots (the rest out of view): assume the square lattice's other axis.
        b = np.linalg.norm(a) * perp
    basis = np.stack([a, b], axis=1)  # (2, 2)
    affine = np.c_[basis, centres[0]]
    for _ in range(2):
        coords = np.linalg.solve(affine[:, :2], (centres - affine[:, 2]).T).T
        index = np.rint(coords).astype(np.int64)
        if np.max(np.abs(coords - index)) > 0.3:
            return None
        if len({tuple(c) for c in index}) != len(index):
            return None
        if np.ptp(index[:, 0]) == 0 or np.ptp(index[:, 1]) == 0:
            break
        design = np.c_[index, np.ones(len(index))]
        affine = np.linalg.lstsq(design, centres, rcond=None)[0].T  # (2, 3)
    # Shift the indices so the first dot (the origin mark) is (0, 0), and the fit with them.
    affine[:, 2] += affine[:, :2] @ index[0]
    return index - index[0], affine


_SIGNED_PERMUTATIONS = [
    np.array(m, dtype=np.int64) * np.array(s, dtype=np.int64)[:, None]
    for m in ([[1, 0], [0, 1]], [[0, 1], [1, 0]])
    for s in itertools.product((1, -1), repeat=2)
]


def _match_layout(index: np.ndarray, layout: GridLayout) -> np.ndarray | None:
    """The one lattice symmetry taking the detected indices onto the layout, or None."""
    want = {tuple(c) for c in layout.index}
    matches = [M for M in _SIGNED_PERMUTATIONS if {tuple(c) for c in index @ M.T} == want]
    return matches[0] if len(matches) == 1 else None


def _reaches_out_of_view(
    index: np.ndarray, affine: np.ndarray, layout: GridLayout, size: tuple[int, int]
) -> bool:
    """Whether the dots are part of the layout whose other dots would fall outside the image."""
    have = {tuple(c) for c in index}
    want = {tuple(c) for c in layout.index}
    for M in _SIGNED_PERMUTATIONS:
        mapped = index @ M.T
        if not {tuple(c) for c in mapped} <= want:
            continue
        # Express the layout's dots in the detected lattice (M is orthogonal: inverse = M.T).
        absent = np.array([c for c in layout.index @ M if tuple(c) not in have])
        if absent.size == 0:
            continue
        px = np.c_[absent, np.ones(len(absent))] @ affine.T
        outside = (
            (px[:, 0] < 0) | (px[:, 1] < 0) | (px[:, 0] > size[0] - 1) | (px[:, 1] > size[1] - 1)
        )
        if outside.any():
            return True
    return False


def _apply_h(H: np.ndarray, xy: np.ndarray) -> np.ndarray:
    m = np.c_[xy, np.ones(len(xy))] @ H.T
    return m[:, :2] / m[:, 2:3]
