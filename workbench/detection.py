"""Detection of one bond: an image pair to a result (the vision stack; imports SciPy and numba).

The stage over a dataset (resume, workers, summary) is `workbench.detect_stage`, which imports
this module only where a bond is computed.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from grasp.params import GraspParams
from grasp.plan import plan_grasp
from recon.detect import detect_bond, view_params
from recon.errors import InputError
from recon.flatfield import FlatField
from recon.io.calib import Calibration
from recon.io.config import config_to_dict
from recon.io.result import DetectResult
from recon.params import DetectConfig, PreprocessConfig, detect_params
from recon.reconstruct import write_lineset_ply
from workbench.detect_stage import read_pair
from workbench.result import result_from_detection


def detect_files(
    c1_path: str | Path,
    c2_path: str | Path,
    calib: Calibration,
    *,
    config: DetectConfig,
    preprocess: PreprocessConfig,
    lineset_path: str | Path | None = None,
    grasp: GraspParams | None = None,
    flat_field: Mapping[str, FlatField] | None = None,
) -> DetectResult:
    """Detect one bond from its two image files (and write its PLY line set if asked).

    With ``grasp`` parameters, a legal bond's grasp is also planned (`grasp.plan.plan_grasp`).
    With ``flat_field`` (camera -> correction) the images of those cameras are flat-field
    corrected first (`recon.flatfield`).

    Raises
    ------
    InputError
        An image is missing, unreadable, truncated or not of the calibration's size, or the
        calibration lacks the frame.
    """
    images = read_pair(c1_path, c2_path, calib)
    return detect_images(
        images, (c1_path, c2_path), calib, config=config, preprocess=preprocess,
        lineset_path=lineset_path, grasp=grasp, flat_field=flat_field,
    )  # fmt: skip


def detect_images(
    images: tuple[np.ndarray, np.ndarray],
    paths: tuple[str | Path, str | Path],
    calib: Calibration,
    *,
    config: DetectConfig,
    preprocess: PreprocessConfig,
    lineset_path: str | Path | None = None,
    grasp: GraspParams | None = None,
    flat_field: Mapping[str, FlatField] | None = None,
) -> DetectResult:
    """Detect one bond from its decoded C1 and C2 images (``paths`` name them in errors)."""
    c1_path, c2_path = paths
    image1, image2 = images
    flat = flat_field or {}
    if "C1" in flat:
        image1 = flat["C1"].correct(image1, path=c1_path)
    if "C2" in flat:
        image2 = flat["C2"].correct(image2, path=c2_path)
    try:
        detection = detect_bond(image1, image2, calib, config, preprocess)
    except InputError as exc:
        if exc.path is None:
            raise InputError(c1_path, exc.detail, key=exc.key) from None
        raise
    if lineset_path is not None and detection.fibers is not None:
        write_lineset_ply(lineset_path, detection.fibers)
    params = {
        **detect_params(config, preprocess),
        **view_params(detection.views, flat_field=sorted(flat)),
    }
    if grasp is None or detection.fibers is None:
        return result_from_detection(detection, params)
    start = time.perf_counter()
    plan = plan_grasp(detection.fibers, grasp, calib)
    grasp_s = time.perf_counter() - start
    return result_from_detection(detection, {**params, **config_to_dict(grasp)}, plan, grasp_s)
