"""What a review shows of one bond: its result, the views it came from, and its truth.

The overlays need what the detection saw in each view (binary image, skeleton, branches,
correspondences), which ``result.json`` does not keep. `gather_bond` runs the detection again
on the bond's images with the parameters recorded in the result, so the overlays show exactly
the analysis that produced the result (the pipeline is deterministic).
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from grasp.params import GraspParams
from recon.detect import Detection, detect_bond
from recon.io.calib import Calibration
from recon.io.config import config_from_mapping
from recon.io.dataset import BondEntry
from recon.io.images import read_image
from recon.io.result import DetectResult, read_result
from recon.io.truth import Truth, read_truth
from recon.params import PreprocessConfig, detect_config_from_mapping
from recon.polyline import arc_length_um
from workbench.study.bond import bond_widths

logger = logging.getLogger("fiberbond.review")


@dataclass(frozen=True)
class ReviewBond:
    """One bond as the review draws it; every 3D point in ``result.frame`` (µm)."""

    id: str
    result: DetectResult
    images: tuple[np.ndarray, np.ndarray]  # (H, W) uint8 of C1 and C2
    detection: Detection  # the detection re-run with the result's parameters
    calib: Calibration
    grasp_params: GraspParams
    widths_um: dict[str, float]  # "A", "B" -> mean width, as the study measures it (µm)
    truth: Truth | None
    multiview_um: dict[str, np.ndarray] | None  # "A", "B" -> (N, 3), a cross-check's fibres

    @property
    def label(self) -> str:
        """A one-line verdict: graspable, unplanned, or the reason it was refused."""
        r = self.result
        if r.graspable:
            return "graspable"
        if r.legal and r.graspable is None:
            return "legal, not planned"
        return f"{'legal, ' if r.legal else ''}{r.reason}"


def configs_from_params(
    params: dict[str, Any], *, source: Path | None
) -> tuple[PreprocessConfig, Any, GraspParams]:
    """Split a result's flat ``params`` into the preprocessing, stereo and grasp configs.

    Each config takes the keys it knows; a key none knows (written by a newer version) is
    logged and left out.
    """
    pre_keys = {f.name for f in dataclasses.fields(PreprocessConfig)}
    grasp_keys = {f.name for f in dataclasses.fields(GraspParams)}
    detect_base = detect_config_from_mapping({}, source=source)
    detect_keys = {"frame"} | {
        f.name
        for part in (detect_base.pairing, detect_base.correspond, detect_base.reconstruct)
        for f in dataclasses.fields(part)
    }
    unknown = sorted(set(params) - pre_keys - grasp_keys - detect_keys)
    if unknown:
        logger.info("%s: params not used to re-run the detection: %s", source, unknown)
    pre = config_from_mapping(
        PreprocessConfig, {k: v for k, v in params.items() if k in pre_keys}, source=source
    )
    detect = detect_config_from_mapping(
        {k: v for k, v in params.items() if k in detect_keys}, source=source
    )
    grasp = config_from_mapping(
        GraspParams, {k: v for k, v in params.items() if k in grasp_keys}, source=source
    )
    return pre, detect, grasp


def grasp_section_um(fiber_um: np.ndarray, point_um: np.ndarray, length_um: float) -> np.ndarray:
    """The stretch of ``fiber_um`` centred on its vertex nearest ``point_um``, ``length_um`` long.

    This is Condition 5's grasping section: the part of the fibre between the jaws.
    """
    s = arc_length_um(fiber_um)
    centre = s[int(np.argmin(np.linalg.norm(fiber_um - point_um, axis=1)))]
    inside = np.abs(s - centre) <= length_um / 2
    return fiber_um[inside]


def gather_bond(
    result_path: Path,
    entry: BondEntry,
    calib: Calibration,
    *,
    multiview_path: Path | None = None,
) -> ReviewBond:
    """Read one bond's result, images and truth, and re-run its detection for the overlays."""
    result = read_result(result_path)
    images = (
        read_image(entry.images["C1"], size=calib.image_size),
        read_image(entry.images["C2"], size=calib.image_size),
    )
    pre, detect, grasp = configs_from_params(result.params, source=result_path)
    detection = detect_bond(images[0], images[1], calib, detect, pre)
    measured = bond_widths(detection, calib, pre)
    widths = {
        name: width
        for name, width in (("A", measured.fiber_a_width_um), ("B", measured.fiber_b_width_um))
        if width is not None
    }
    multiview = None
    if multiview_path is not None and multiview_path.is_file():
        cross = read_result(multiview_path)
        multiview = cross.fibers_um
    return ReviewBond(
        id=entry.id,
        result=result,
        images=images,
        detection=detection,
        calib=calib,
        grasp_params=grasp,
        widths_um=widths,
        truth=None if entry.truth is None else read_truth(entry.truth),
        multiview_um=multiview,
    )
