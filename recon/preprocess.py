"""Iterative thresholding of Sec. III.A: the bond as the brightest image that is still one object.

A pixel is foreground at threshold ``t`` when its grey value is ``>= t``. An object's "diameter"
is the larger side of its bounding box (px): it is what the paper's "blobs which have smaller
diameters than D pixels" needs, it is cheap, and it merges exactly under union-find (the box of
a union is the box of the boxes).

At the low threshold ``T`` every 8-connected blob with a diameter below ``D`` is trash and is
removed; the single remaining object ``O_T`` is the mask. Then the threshold rises one grey
level at a time, thresholding the masked image, until the image no longer holds exactly one
object; the last one-object image is kept. Two counting rules (``variant``):

``"paper"``
    The paper's: small blobs are removed once, at ``T``; at every higher level every object
    counts, however small.
``"ignore-small"``
    Fragments smaller than ``D`` are ignored at every level, so noise pixels breaking off a
    ragged edge do not end the walk. A short fibre arm that breaks off below ``D`` would then
    vanish and the bond would lose an end, so a fragment of diameter ``>= arm_px`` (a fibre
    piece, not noise: a fibre width's worth) also counts. ``arm_px >= D`` gives the pure
    variant.

The default is the paper's rule, chosen by accuracy on synthetic bonds from the workbench
renderer (40 bonds, seed 777, full resolution, both views; ``scripts/bench_recon.py``): the
centrelines come out equally good (median 0.41 px from the truth either way), but walking on
past the first split only erodes the dim stretches of the fibres (under crossed polarizers a
fibre along the polarizer axis is 2-5x dimmer), so the fibre ends recede: the 90th percentile
of the distance from a true end to the nearest skeleton end is 3.3 px with "paper", 19.8 px
with "ignore-small" and 62 px with its unguarded form (whole arms lost), and the grasp
conditions need those ends (d_e).

Because each level masks by the previous object, the walk goes down the component tree of the
image inside ``O_T``: one flooding pass (`recon._flood.flood_counts`) gives the count at every
level at once. `threshold_literal` is the loop as written (one labelling per level), the
reference for `threshold_fast`. The count is not monotone in ``t`` (1, 2, 1 happens), so no
bisection.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import cv2
import numpy as np

from recon._flood import fill_small_holes, flood_counts, low_object
from recon.edt import BackgroundDistance, background_distance_of
from recon.errors import ImageError, InputError
from recon.params import Variant
from recon.reasons import Reason

logger = logging.getLogger("fiberbond.preprocess")

VARIANTS: tuple[Variant, ...] = ("paper", "ignore-small")


@dataclass(frozen=True)
class ThresholdResult:
    """The outcome of the iterative threshold on one image."""

    reason: Reason | None  # None, "no-object", "several-objects" or "out-of-view"
    threshold_dn: int  # level of `binary` (T when the image has no single object at T)
    single_max_dn: int  # highest level of the one-object range starting at T
    stable_levels: int  # grey levels T..single_max_dn the bond stays one object (0 if reason)
    levels_walked: int  # labellings the literal loop does above T (the last one splits)
    counts: np.ndarray  # (256,) int64 objects counted at each level; -1 where not computed
    binary: np.ndarray  # (H, W) bool, the bond at `threshold_dn` (objects >= D if reason)


def threshold_literal(
    image_u8: np.ndarray,
    *,
    low_dn: int = 30,
    diameter_px: int = 100,
    variant: Variant = "paper",
    arm_px: int = 20,
    margin_dn: int = 0,
    level_fraction: float = 1.0,
) -> ThresholdResult:
    """Run the iterative threshold as the paper describes it: one labelling per grey level.

    Parameters
    ----------
    image_u8 : (H, W) uint8 image, fibres bright.
    low_dn : the low threshold T (DN), Table I.
    diameter_px : the maximum trash diameter D (px), Table I.
    variant : counting rule at the levels above T (module docstring).
    arm_px : in ``"ignore-small"``, fragments at least this large count as objects.
    margin_dn : use the level this many DN below the highest one-object level (not below T).
    level_fraction : use the level this far from T up to the highest one-object level (1: the
        paper's highest; 0.5 halfway, where a fibre as dim as the walk's limit has its edge at
        half its brightness), then ``margin_dn`` below it.

    Returns
    -------
    ThresholdResult
    """
    image = _check(image_u8, variant, level_fraction)
    early, obj = _object_at_low(image, low_dn, diameter_px)
    if early is not None:
        return early
    arm = min(arm_px, diameter_px)
    counts = np.full(256, -1, np.int64)
    counts[low_dn] = 1
    last = obj
    level = low_dn + 1
    while level <= 255:
        binary = (image >= level) & obj
        n, labels, stats, _ = cv2.connectedComponentsWithStats(
            binary.view(np.uint8), connectivity=8
        )
        diam = np.maximum(stats[1:, cv2.CC_STAT_WIDTH], stats[1:, cv2.CC_STAT_HEIGHT])
        count = _count(variant, n - 1, int(np.sum(diam >= diameter_px)), int(np.sum(diam >= arm)))
        counts[level] = count
        if count != 1:
            break
        if variant == "paper":
            last = binary
        else:
            last = labels == 1 + int(np.argmax(diam))
        level += 1
    single_max = level - 1
    use = _chosen_level(low_dn, single_max, level_fraction, margin_dn)
    if use != single_max:
        last = _object_at(image, obj, use, variant, diameter_px)
    return ThresholdResult(
        reason=None,
        threshold_dn=use,
        single_max_dn=single_max,
        stable_levels=single_max - low_dn + 1,
        levels_walked=min(level, 255) - low_dn,
        counts=counts,
        binary=last,
    )


def threshold_fast(
    image_u8: np.ndarray,
    *,
    low_dn: int = 30,
    diameter_px: int = 100,
    variant: Variant = "paper",
    arm_px: int = 20,
    margin_dn: int = 0,
    level_fraction: float = 1.0,
) -> ThresholdResult:
    """Give `threshold_literal`'s result from one flooding pass over the object at T.

    ``O_T`` comes from one compiled union-find labelling of the pixels at T (OpenCV lists
    them, `recon._flood.low_object` joins them), the counts of every level from
    `recon._flood.flood_counts` on its bounding box; one labelling at the chosen level then
    gives the binary image. Parameters and
    result as `threshold_literal` (``counts`` is filled for every level from T up).
    """
    image = _check(image_u8, variant, level_fraction)
    h, w = image.shape
    # image >= T (OpenCV floors a fractional threshold of an 8-bit image).
    _, above_low = cv2.threshold(image, low_dn - 0.5, 255, cv2.THRESH_BINARY)
    n_low = cv2.countNonZero(above_low)
    if n_low > h * w // 4:
        # A dense image (noise, glare): OpenCV labels it faster.
        early, obj = _object_at_low(image, low_dn, diameter_px)
        if early is not None:
            return early
        rows = np.flatnonzero(obj.any(axis=1))
        cols = np.flatnonzero(obj.any(axis=0))
        r0, r1, c0, c1 = int(rows[0]), int(rows[-1]), int(cols[0]), int(cols[-1])
        obj_box = np.ascontiguousarray(obj[r0 : r1 + 1, c0 : c1 + 1])
    else:
        points = cv2.findNonZero(above_low) if n_low else None
        points = np.zeros((0, 2), np.int32) if points is None else points.reshape(-1, 2)
        n_big, r0, r1, c0, c1, obj_box = low_object(image, points, low_dn, diameter_px)
        if n_big != 1:
            every = obj_box if n_big > 1 else np.zeros(image.shape, bool)
            return _early("no-object" if n_big == 0 else "several-objects", low_dn, n_big, every)
        if r0 == 0 or c0 == 0 or r1 == h - 1 or c1 == w - 1:
            whole = np.zeros(image.shape, bool)
            whole[r0 : r1 + 1, c0 : c1 + 1] = obj_box
            return _early("out-of-view", low_dn, 1, whole)
    arm = min(arm_px, diameter_px)
    box = np.s_[r0 : r1 + 1, c0 : c1 + 1]
    image_box = np.ascontiguousarray(image[box])
    obj_points = cv2.findNonZero(obj_box.view(np.uint8)).reshape(-1, 2)
    n_all, n_d, n_arm = flood_counts(image_box, obj_points, low_dn, diameter_px, arm)
    if variant == "paper":
        counts = n_all
    else:
        counts = np.where(n_d >= 1, n_arm, 0)
    counts[:low_dn] = -1
    above = np.flatnonzero(counts[low_dn + 1 :] != 1)
    stop = low_dn + 1 + int(above[0]) if above.size else 256
    single_max = stop - 1
    use = _chosen_level(low_dn, single_max, level_fraction, margin_dn)
    binary = np.zeros(image.shape, bool)
    binary[box] = _object_at(image_box, obj_box, use, variant, diameter_px)
    return ThresholdResult(
        reason=None,
        threshold_dn=use,
        single_max_dn=single_max,
        stable_levels=single_max - low_dn + 1,
        levels_walked=min(stop, 255) - low_dn,
        counts=counts,
        binary=binary,
    )


def clean_mask(binary: np.ndarray, *, hole_area_px: int, smooth_sigma_px: float) -> np.ndarray:
    """Fill small holes and smooth the ragged one-object mask before thinning.

    Holes (4-connected background regions enclosed by the object) of at most ``hole_area_px``
    pixels are filled. The outline is then smoothed by blurring the mask with a Gaussian of
    ``smooth_sigma_px`` and keeping where it is at least one half (a local majority vote: it
    removes the one-pixel bumps and notches a noisy threshold leaves, which thinning would turn
    into spurs). The smoothing is dropped when it would split the object (at the highest
    one-object level the bond has a thin neck by construction).

    Parameters
    ----------
    binary : (H, W) bool, one 8-connected object.
    hole_area_px : largest hole to fill (px).
    smooth_sigma_px : Gaussian sigma of the smoothing (px); 0 skips smoothing.

    Returns
    -------
    (H, W) bool
    """
    if not binary.any():
        return binary.copy()
    pad = int(np.ceil(3 * smooth_sigma_px)) + 2
    rows = np.flatnonzero(binary.any(axis=1))
    cols = np.flatnonzero(binary.any(axis=0))
    r0, r1 = max(rows[0] - pad, 0), min(rows[-1] + pad + 1, binary.shape[0])
    c0, c1 = max(cols[0] - pad, 0), min(cols[-1] + pad + 1, binary.shape[1])
    crop = np.zeros((r1 - r0 + 2, c1 - c0 + 2), np.uint8)
    crop[1:-1, 1:-1] = binary[r0:r1, c0:c1]
    crop = fill_holes(crop, hole_area_px)
    if smooth_sigma_px > 0:
        blurred = cv2.GaussianBlur(crop.astype(np.float32), (0, 0), smooth_sigma_px)
        smooth = (blurred >= 0.5).view(np.uint8)
        if cv2.connectedComponents(smooth, connectivity=8)[0] == 2:
            crop = smooth
    out = np.zeros_like(binary)
    out[r0:r1, c0:c1] = crop[1:-1, 1:-1].astype(bool)
    return out


def fill_holes(mask_u8: np.ndarray, hole_area_px: int) -> np.ndarray:
    """Fill the holes of at most ``hole_area_px`` pixels of a 0/1 mask whose border row and
    column are all 0 (the outside); return the filled 0/1 uint8 mask.

    A hole is a 4-connected region of 0 that does not reach the border. OpenCV's scan-line
    flood marks the outside from a corner, a compiled breadth-first pass sizes and fills the
    few holes left (`recon._flood.fill_small_holes`): a labelling of the whole background with
    statistics (`fill_holes_reference`, the same result) costs ten times more on a bond's box.
    """
    out = mask_u8.copy()
    cv2.floodFill(out, None, (0, 0), 2, flags=4)
    fill_small_holes(out, hole_area_px)
    return (out == 1).view(np.uint8)


def fill_holes_reference(mask_u8: np.ndarray, hole_area_px: int) -> np.ndarray:
    """`fill_holes` by labelling the background: the reference of its equivalence test."""
    out = mask_u8.copy()
    _, labels, stats, _ = cv2.connectedComponentsWithStats(1 - out, connectivity=4)
    outside = labels[0, 0]
    small = np.flatnonzero(stats[:, cv2.CC_STAT_AREA] <= hole_area_px)
    small = small[small != outside]
    if small.size:
        out[np.isin(labels, small)] = 1
    return out


def background_distance(binary: np.ndarray) -> BackgroundDistance:
    """Distances to the background of a bool mask's pixels, over its bounding box.

    The box grows by one pixel on every side that is not the image's edge (no pixel beyond
    that ring can be nearer than the ring); nothing beyond the image's edge is background, as
    in a distance transform of the whole image (`recon.edt`).
    """
    rows = np.flatnonzero(binary.any(axis=1))
    cols = np.flatnonzero(binary.any(axis=0))
    if rows.size == 0:
        return background_distance_of(np.zeros((0, 0), bool))
    r0, c0 = max(int(rows[0]) - 1, 0), max(int(cols[0]) - 1, 0)
    return background_distance_of(binary[r0 : rows[-1] + 2, c0 : cols[-1] + 2], (c0, r0))


def _check(image_u8: np.ndarray, variant: str, level_fraction: float = 1.0) -> np.ndarray:
    if not 0 <= level_fraction <= 1:
        raise InputError(None, f"expected 0 to 1, got {level_fraction!r}", key="level_fraction")
    if not isinstance(image_u8, np.ndarray) or image_u8.ndim != 2 or image_u8.dtype != np.uint8:
        got = getattr(image_u8, "dtype", type(image_u8).__name__)
        shape = getattr(image_u8, "shape", "?")
        raise ImageError(None, f"expected a 2D uint8 image, got {got} of shape {shape}")
    if variant not in VARIANTS:
        raise InputError(None, f"expected one of {VARIANTS}, got {variant!r}", key="variant")
    return image_u8


def _object_at_low(
    image: np.ndarray, low_dn: int, diameter_px: int
) -> tuple[ThresholdResult | None, np.ndarray]:
    """Label ``image >= T``, drop trash below ``D``; return a failed result or the object."""
    _, labels, stats, _ = cv2.connectedComponentsWithStats(
        (image >= low_dn).view(np.uint8), connectivity=8
    )
    diam = np.maximum(stats[1:, cv2.CC_STAT_WIDTH], stats[1:, cv2.CC_STAT_HEIGHT])
    big = 1 + np.flatnonzero(diam >= diameter_px)
    keep = np.isin(labels, big) if big.size != 1 else labels == big[0]
    reason: Reason | None = None
    if big.size == 0:
        reason = "no-object"
    elif big.size > 1:
        reason = "several-objects"
    else:
        x, y, w, h = stats[big[0], :4]
        if x == 0 or y == 0 or x + w == image.shape[1] or y + h == image.shape[0]:
            reason = "out-of-view"
    if reason is None:
        return None, keep
    return _early(reason, low_dn, big.size, keep), keep


def _early(reason: Reason, low_dn: int, n_big: int, binary: np.ndarray) -> ThresholdResult:
    """The result of an image without a single bond inside the frame at T."""
    logger.info("iterative threshold stops at T=%d: %s", low_dn, reason)
    counts = np.full(256, -1, np.int64)
    counts[low_dn] = n_big
    return ThresholdResult(reason, low_dn, low_dn, 0, 0, counts, binary)


def _chosen_level(low_dn: int, single_max_dn: int, level_fraction: float, margin_dn: int) -> int:
    """The level kept: ``level_fraction`` of the way from T to the top, ``margin_dn`` below."""
    top = low_dn + int(np.floor(level_fraction * (single_max_dn - low_dn) + 1e-9))
    return max(low_dn, top - margin_dn)


def _count(variant: Variant, n_all: int, n_d: int, n_arm: int) -> int:
    if variant == "paper":
        return n_all
    return n_arm if n_d >= 1 else 0


def _object_at(
    image: np.ndarray, obj: np.ndarray, level: int, variant: Variant, diameter_px: int
) -> np.ndarray:
    """The bond at ``level`` inside ``obj``: all of it, or its one piece ``>= D``."""
    binary = (image >= level) & obj
    if variant == "paper":
        return binary
    _, labels, stats, _ = cv2.connectedComponentsWithStats(binary.view(np.uint8), connectivity=8)
    diam = np.maximum(stats[1:, cv2.CC_STAT_WIDTH], stats[1:, cv2.CC_STAT_HEIGHT])
    return labels == 1 + int(np.argmax(diam))
