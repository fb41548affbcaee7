"""The detection pipeline: an image pair and a calibration in, the bond's 3D fibres out.

Steps 1-3a run per view (`recon.analyse`), then pairing (3b, `recon.pairing`),
correspondences (4, `recon.correspond`) and triangulation (5, `recon.reconstruct`). The grasp
search (III.D-E) is a later step that takes `Detection.fibers`.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from recon.analyse import ImageAnalysis, analyse_image
from recon.centreline import refine_fibers
from recon.correspond import FiberCorrespondence, match_fibers
from recon.errors import InputError
from recon.io.calib import Calibration
from recon.pairing import Pairing, pair_fibers
from recon.params import DetectConfig, PreprocessConfig
from recon.reasons import Reason
from recon.reconstruct import reconstruct_fibers
from recon.types import Fibers3D

logger = logging.getLogger("fiberbond.detect")


def view_params(views: tuple[ImageAnalysis, ...], *, flat_field: list[str]) -> dict[str, Any]:
    """What preprocessing found per view, for a result's ``params`` (docs/formats.md).

    ``flat_field`` (the cameras whose images were flat-field corrected first), and per camera
    analysed
    (C1 first; C2 is absent when C1 failed): the pixels replaced as sensor defects
    ``defects_replaced``, the background's noise ``noise_dn`` (None when
    not estimated), the starting threshold ``threshold_start_dn`` (T) and the chosen level
    ``threshold_dn``.
    """
    cameras = ("C1", "C2")[: len(views)]
    return {
        "flat_field": flat_field,
        "defects_replaced": {c: v.defects_replaced for c, v in zip(cameras, views, strict=True)},
        "noise_dn": {c: v.noise_dn for c, v in zip(cameras, views, strict=True)},
        "threshold_start_dn": {c: v.low_dn for c, v in zip(cameras, views, strict=True)},
        "threshold_dn": {c: v.threshold_dn for c, v in zip(cameras, views, strict=True)},
    }


@dataclass(frozen=True)
class Detection:
    """What the pipeline found; ``fibers`` is set exactly when the bond is legal."""

    legal: bool
    reason: Reason | None
    frame: str
    fibers: Fibers3D | None
    views: tuple[ImageAnalysis, ...]  # the analyses made, C1 first (stops at a failing view)
    pairing: Pairing | None
    correspondences: tuple[FiberCorrespondence, FiberCorrespondence] | None
    timing_s: dict[str, float]  # preprocess, pair, reconstruct, total (seconds)


def detect_bond(
    image_c1: np.ndarray,
    image_c2: np.ndarray,
    calib: Calibration,
    config: DetectConfig,
    preprocess: PreprocessConfig,
) -> Detection:
    """Find the bond in both views and reconstruct its two fibres in ``config.frame``.

    Parameters
    ----------
    image_c1, image_c2 : (H, W) uint8 images of C1 and C2, of the calibration's image size.
    calib : the calibration (camera matrices of ``config.frame``, t_c).
    config : stereo parameters.
    preprocess : per-view preprocessing parameters (Table I's T, D, W).

    Returns
    -------
    Detection
        ``legal`` False with a reason code of the first step that failed, else the fibres.

    Raises
    ------
    InputError
        The images differ in size from each other or from the calibration, or the calibration
        lacks ``config.frame``.
    """
    start = time.perf_counter()
    width, height = calib.image_size
    for name, image in (("C1", image_c1), ("C2", image_c2)):
        if image.shape != (height, width):
            raise InputError(
                None,
                f"{name} image is {image.shape[1]}x{image.shape[0]} px, the calibration's "
                f"image_size is {width}x{height}",
            )
    P1, P2 = calib.camera_pair(config.frame)
    pixel_um = calib.pixel_size_um()
    timing = {"preprocess": 0.0, "pair": 0.0, "reconstruct": 0.0}
    views: list[ImageAnalysis] = []

    def fail(reason: Reason, pairing: Pairing | None = None) -> Detection:
        timing["total"] = time.perf_counter() - start
        return Detection(False, reason, config.frame, None, tuple(views), pairing, None, timing)

    for image in (image_c1, image_c2):
        t0 = time.perf_counter()
        view = analyse_image(image, preprocess, pixel_size_um=pixel_um)
        timing["preprocess"] += time.perf_counter() - t0
        views.append(view)
        if view.reason is not None:
            return fail(view.reason)
    bond1, bond2 = views[0].bond, views[1].bond
    if bond1 is None or bond2 is None:
        raise RuntimeError("analyse_image returned no bond and no reason")
    t0 = time.perf_counter()
    pairing = pair_fibers(bond1, bond2, calib.t_c_px, config.pairing, pixel_size_um=pixel_um)
    timing["pair"] = time.perf_counter() - t0
    if pairing.reason is not None or pairing.fibers_c2_px is None:
        return fail("pairing", pairing)
    t0 = time.perf_counter()
    fibers1, fibers2 = bond1.fibers_px, pairing.fibers_c2_px
    sigma1 = sigma2 = None
    if config.correspond.centreline == "profile":
        # The images with their sensor defects replaced: a hot pixel is no edge.
        image1, image2 = views[0].image, views[1].image
        lines1 = refine_fibers(image1, fibers1, w_um=preprocess.W_um, pixel_size_um=pixel_um)
        lines2 = refine_fibers(image2, fibers2, w_um=preprocess.W_um, pixel_size_um=pixel_um)
        fibers1 = tuple(c.points_px for c in lines1)
        fibers2 = tuple(c.points_px for c in lines2)
        sigma1 = tuple(c.sigma_px for c in lines1)
        sigma2 = tuple(c.sigma_px for c in lines2)
    corr = match_fibers(
        fibers1,
        fibers2,
        P1,
        P2,
        config.correspond,
        pixel_size_um=pixel_um,
        t_c_px=calib.t_c_px,
        sigma1_px=sigma1,
        sigma2_px=sigma2,
    )
    if corr[0] is None or corr[1] is None:
        timing["reconstruct"] = time.perf_counter() - t0
        return fail("correspondence", pairing)
    fibers = reconstruct_fibers(
        corr[0], corr[1], P1, P2, config.reconstruct, frame=config.frame, pixel_size_um=pixel_um
    )
    timing["reconstruct"] = time.perf_counter() - t0
    timing["total"] = time.perf_counter() - start
    return Detection(
        True, None, config.frame, fibers, tuple(views), pairing, (corr[0], corr[1]), timing
    )
