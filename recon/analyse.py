"""Per-image analysis: iterative threshold, clean-up, skeleton, graph and sorted branches.

`analyse_image` runs the paper's steps 1-3a on one view (III.A and the first half of III.B):
the bond's binary image, its pruned skeleton and graph, the legality checks and, for a legal
bond, the `recon.types.BondSkeleton2D` with B1..B4 (B5) and F, F' of Eq. (5).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import cv2
import numpy as np

from recon.background import constant_background, estimate_background
from recon.branches import sort_branches
from recon.defects import correct_defects
from recon.errors import InputError
from recon.params import PreprocessConfig
from recon.preprocess import clean_mask, threshold_fast, threshold_literal
from recon.reasons import Reason
from recon.skeleton import SkeletonGraph, skeleton_graph, thin
from recon.types import BondSkeleton2D

logger = logging.getLogger("fiberbond.analyse")


@dataclass(frozen=True)
class ImageAnalysis:
    """One view's bond: binary image, skeleton, graph and sorted branches, or why not."""

    reason: Reason | None  # None for a legal bond, else a recon.reasons code
    threshold_dn: int  # level of the binary image (T when the bond failed at T)
    stable_levels: int  # grey levels from T the bond stays one object (0 when failed at T)
    levels_walked: int  # labellings the literal loop needs above T
    counts: np.ndarray  # (256,) int64 objects counted at each level; -1 where not computed
    binary: np.ndarray  # (H, W) bool, the cleaned mask that was thinned
    skeleton: np.ndarray  # (H, W) bool, the pruned skeleton
    graph: SkeletonGraph | None  # None when the bond failed at the threshold
    bond: BondSkeleton2D | None  # None unless legal
    background: str  # what was taken off before thresholding: "grid" or "none"
    image: np.ndarray  # (H, W) uint8, the input with its sensor defects replaced (or as it is)
    defects_replaced: int  # pixels replaced as sensor defects (0 with defects_k_sigma = 0)
    noise_dn: float  # robust noise standard deviation of the background (DN)
    low_dn: int  # the low threshold T the walk started from (DN, of the thresholded image)
    timings_s: dict[str, float] = field(default_factory=dict)  # step -> seconds, and "total"


@dataclass(frozen=True)
class PreparedImage:
    """One image made ready for III.A's walk: defects replaced, smoothed, background off."""

    image: np.ndarray  # (H, W) uint8, the input with its sensor defects replaced (or as it is)
    defects_replaced: int  # pixels replaced as sensor defects
    walk: np.ndarray  # (H, W) uint8, the image the iterative threshold walks on
    noise_dn: float | None  # the background's noise (DN); None when neither background nor T
    low_dn: int  # the low threshold T (DN) of ``walk``


def prepare_image(
    image_u8: np.ndarray, config: PreprocessConfig, *, pixel_size_um: float
) -> PreparedImage:
    """Replace defects, smooth, take the background off and choose the low threshold T.

    Isolated defective pixels are replaced first (``defects_k_sigma``, `recon.defects`); the
    corrected image is what every later step of the bond reads, the centreline profiles
    included. With ``background = "grid"`` the image's own background (`recon.background`) is
    subtracted and T counts from it; with ``"none"`` the image is thresholded as it is (the
    paper), and ``T = "auto"`` counts from its median. ``T = "auto"`` is ``k_sigma`` robust
    noise standard deviations (of the smoothed image, at least half a DN: the 8-bit rounding)
    above that.
    """
    image, replaced = image_u8, 0
    if config.defects_k_sigma > 0:
        fixed = correct_defects(image_u8, k_sigma=config.defects_k_sigma)
        image, replaced = fixed.image, fixed.replaced
    walk = image
    if config.denoise_um > 0:
        sigma_px = config.denoise_um / pixel_size_um
        # A kernel of +-2 sigma: OpenCV's default +-4 sigma for 8 bits costs several times more.
        size = 2 * int(np.ceil(2 * sigma_px)) + 1
        walk = cv2.GaussianBlur(walk, (size, size), sigma_px)
    base_dn = 0.0
    if config.background == "grid":
        background = estimate_background(
            walk, pixel_size_um=pixel_size_um, cell_um=config.background_cell_um
        )
        walk = background.subtract(walk)
        noise_dn = background.noise_dn
    elif config.T == "auto":
        base_dn, noise_dn = constant_background(walk)
    else:
        return PreparedImage(image, replaced, walk, None, config.T)
    if config.T != "auto":
        return PreparedImage(image, replaced, walk, noise_dn, config.T)
    low = int(np.ceil(base_dn + config.k_sigma * max(noise_dn, 0.5)))
    return PreparedImage(image, replaced, walk, noise_dn, min(max(low, 1), 255))


def analyse_image(
    image_u8: np.ndarray, config: PreprocessConfig, *, pixel_size_um: float
) -> ImageAnalysis:
    """Find the bond in one image and sort its skeleton into fibres F and F' (III.A-B, Eq. 5).

    Parameters
    ----------
    image_u8 : (H, W) uint8 greyscale image, fibres bright on dark.
    config : preprocessing parameters.
    pixel_size_um : µm per pixel on the sample plane (converts W and the µm sizes to px).

    Returns
    -------
    ImageAnalysis
        ``reason`` is ``no-object``, ``several-objects`` or ``out-of-view`` from the threshold,
        ``end-points`` or ``branch-points`` from the skeleton, or None with ``bond`` set.
    """
    if not np.isfinite(pixel_size_um) or pixel_size_um <= 0:
        raise InputError(None, f"expected a positive pixel size, got {pixel_size_um!r}")
    times: dict[str, float] = {}
    t0 = time.perf_counter()
    prepared = prepare_image(image_u8, config, pixel_size_um=pixel_size_um)
    low_dn = prepared.low_dn
    tb = time.perf_counter()
    times["background"] = tb - t0
    run = threshold_fast if config.method == "fast" else threshold_literal
    result = run(
        prepared.walk,
        low_dn=low_dn,
        diameter_px=config.D_px,
        variant=config.variant,
        arm_px=max(1, round(config.arm_um / pixel_size_um)),
        margin_dn=config.margin_dn,
        level_fraction=config.level_fraction,
    )
    t1 = time.perf_counter()
    times["threshold"] = t1 - tb
    common = dict(
        background=config.background,
        image=prepared.image,
        defects_replaced=prepared.defects_replaced,
        noise_dn=prepared.noise_dn,
        low_dn=low_dn,
        threshold_dn=result.threshold_dn,
        stable_levels=result.stable_levels,
        levels_walked=result.levels_walked,
        counts=result.counts,
    )
    if result.reason is not None:
        times["total"] = t1 - t0
        empty = np.zeros_like(result.binary)
        return ImageAnalysis(
            reason=result.reason,
            binary=result.binary,
            skeleton=empty,
            graph=None,
            bond=None,
            timings_s=times,
            **common,  # type: ignore[arg-type]
        )
    binary = clean_mask(
        result.binary,
        hole_area_px=round(config.hole_area_um2 / pixel_size_um**2),
        smooth_sigma_px=config.smooth_sigma_um / pixel_size_um,
    )
    t2 = time.perf_counter()
    times["clean"] = t2 - t1
    raw = thin(binary, method=config.thinning)
    t3 = time.perf_counter()
    times["thin"] = t3 - t2
    graph = skeleton_graph(raw, spur_px=config.spur_um / pixel_size_um)
    t4 = time.perf_counter()
    times["graph"] = t4 - t3
    reason, bond = sort_branches(
        graph,
        max_width_px=config.W_um / pixel_size_um,
        direction_px=config.direction_um / pixel_size_um,
        gap_rule=config.gap_rule,
        binary=binary,
        corner_fill_px=config.corner_fill_um / pixel_size_um,
    )
    t5 = time.perf_counter()
    times["sort"] = t5 - t4
    times["total"] = t5 - t0
    if reason is not None:
        logger.info("illegal skeleton: %s", reason)
    return ImageAnalysis(
        reason=reason,
        binary=binary,
        skeleton=graph.to_mask(binary.shape),
        graph=graph,
        bond=bond,
        timings_s=times,
        **common,  # type: ignore[arg-type]
    )
