"""Detection stages: one image pair to a result, and every bond of a dataset to result files."""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from grasp.params import GraspParams
from grasp.plan import plan_grasp
from recon.analyse import PreprocessConfig
from recon.detect import DetectConfig, detect_bond, detect_params, view_params
from recon.errors import InputError
from recon.flatfield import FlatField, read_flat_field
from recon.io.calib import Calibration, read_calib
from recon.io.config import config_to_dict
from recon.io.dataset import Dataset, read_dataset
from recon.io.images import read_image
from recon.io.result import DetectResult, write_result
from recon.io.summary import DetectSummary, write_summary
from recon.reconstruct import write_lineset_ply
from workbench.result import result_from_detection

logger = logging.getLogger("fiberbond.detection")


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
    image1 = read_image(c1_path, size=calib.image_size)
    image2 = read_image(c2_path, size=calib.image_size)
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


def dataset_flat_field(dataset: Dataset, size: tuple[int, int]) -> dict[str, FlatField] | None:
    """Read the dataset's dark and flat frames into one correction per camera (None: none).

    Raises
    ------
    ImageError
        A frame is missing, unreadable, not of ``size`` (the calibration's), or the flat is
        saturated or not brighter than the dark somewhere.
    """
    if dataset.flat_field is None:
        return None
    return {
        cam: read_flat_field(frames.dark, frames.flat, size=size)
        for cam, frames in dataset.flat_field.items()
    }


@dataclass(frozen=True)
class DatasetSummary:
    """Counts of a dataset run, and the bonds that had no result because of an error."""

    legal: int
    graspable: int
    illegal: int
    errors: dict[str, str]  # bond id -> error message
    reasons: dict[str, int]  # reason code -> bonds
    seconds: float
    path: Path  # the summary.json written beside the results


def detect_dataset(
    dataset_path: str | Path,
    out_dir: str | Path,
    *,
    config: DetectConfig,
    preprocess: PreprocessConfig,
    grasp: GraspParams | None = None,
    calib_path: str | Path | None = None,
) -> DatasetSummary:
    """Detect every bond of a dataset into ``out_dir/<id>.json`` and write ``summary.json``.

    With ``grasp`` parameters, each legal bond's grasp is also planned. ``calib_path`` replaces
    the dataset's own calibration (e.g. one solved from its calibration sequence).

    A bond whose inputs are bad, or that meets an unexpected error (logged with its
    traceback), gets no result file (an older one of that id is removed, since it no longer
    describes the inputs) and is listed with its error in the summary; the run goes on. A bad
    dataset or calibration file, or flat-field frames that cannot be used, stop the run before
    anything is written.
    """
    start = time.perf_counter()
    dataset = read_dataset(dataset_path)
    calib = read_calib(dataset.calib if calib_path is None else calib_path)
    calib.camera_pair(config.frame)
    flat_field = dataset_flat_field(dataset, calib.image_size)
    out = Path(out_dir)
    legal = graspable = illegal = 0
    errors: dict[str, str] = {}
    reasons: dict[str, int] = {}
    for entry in dataset.bonds:
        target = out / f"{entry.id}.json"
        try:
            result = detect_files(
                entry.images["C1"],
                entry.images["C2"],
                calib,
                config=config,
                preprocess=preprocess,
                grasp=grasp,
                flat_field=flat_field,
            )
        except InputError as exc:
            logger.warning("bond %s: %s", entry.id, exc)
            errors[entry.id] = str(exc)
        except Exception as exc:  # a bug on one bond must not lose the others' results
            logger.exception("bond %s: internal error", entry.id)
            errors[entry.id] = f"internal error: {type(exc).__name__}: {exc}"
        else:
            write_result(target, result)
            legal += result.legal
            graspable += bool(result.graspable)
            illegal += not result.legal
            if result.reason is not None:
                reasons[result.reason] = reasons.get(result.reason, 0) + 1
            continue
        target.unlink(missing_ok=True)
    seconds = time.perf_counter() - start
    params = {
        **detect_params(config, preprocess),
        **(config_to_dict(grasp) if grasp is not None else {}),
    }
    path = write_summary(
        out / "summary.json",
        DetectSummary(
            str(Path(dataset_path)), str(calib.source), legal, graspable, illegal, reasons,
            errors, params, seconds,
        ),
    )  # fmt: skip
    return DatasetSummary(legal, graspable, illegal, errors, reasons, seconds, path)
