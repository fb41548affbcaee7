"""The detect stage over a dataset: resume, run on workers, summary (a light module).

`detect_dataset` reads the dataset and calibration, checks which results are current and hands
the rest to the bond executor (`workbench.executor.run_bonds`). Nothing here imports the vision
stack (SciPy, numba, OpenCV): the parent of a pool run only dispatches, and its workers fork
from a server that has imported it (`workbench.preload.DETECT`). A bond's work imports
`workbench.detection` when it first computes; a run in this process imports it (the
executor's ``preload``) while its reader decodes the first bond.
"""

from __future__ import annotations

import logging
import os
import tempfile
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from grasp.params import GraspParams
from recon.errors import FormatError, OutputError
from recon.io.calib import Calibration, read_calib
from recon.io.config import config_to_dict
from recon.io.dataset import BondEntry, Dataset, read_dataset
from recon.io.result import result_document
from recon.io.summary import DetectSummary, write_summary
from recon.params import DetectConfig, PreprocessConfig, detect_params
from workbench import preload
from workbench.executor import run_bonds

if TYPE_CHECKING:
    from recon.flatfield import FlatField

logger = logging.getLogger("fiberbond.detection")

STAGE = "detect"
"""The stage name in the provenance block of each detection result."""


def read_pair(
    c1_path: str | Path, c2_path: str | Path, calib: Calibration
) -> tuple[np.ndarray, np.ndarray]:
    """Decode a bond's C1 and C2 images, checked against the calibration's image size."""
    # OpenCV and Pillow are imported where images are decoded: not in a pool's parent.
    from recon.io.images import read_image

    return read_image(c1_path, size=calib.image_size), read_image(c2_path, size=calib.image_size)


@dataclass(frozen=True)
class DetectWork:
    """The detect stage's work on one bond of a dataset, for `workbench.executor.run_bonds`."""

    calib: Calibration
    config: DetectConfig
    preprocess: PreprocessConfig
    grasp: GraspParams | None
    flat_field: Mapping[str, FlatField] | None = None

    def load(self, entry: BondEntry) -> tuple[np.ndarray, np.ndarray]:
        """Decode the bond's two images."""
        return read_pair(entry.images["C1"], entry.images["C2"], self.calib)

    def compute(self, entry: BondEntry, loaded: tuple[np.ndarray, np.ndarray]) -> dict[str, Any]:
        """Detect (and plan) the bond: its ``result.json`` document."""
        from workbench.detection import detect_images  # the vision stack (preload.DETECT)

        result = detect_images(
            loaded, (entry.images["C1"], entry.images["C2"]), self.calib, config=self.config,
            preprocess=self.preprocess, grasp=self.grasp, flat_field=self.flat_field,
        )  # fmt: skip
        return result_document(result)

    def summarise(self, doc: Mapping[str, Any]) -> dict[str, Any]:
        """The legality, graspability and reason of a result document."""
        legal, graspable, reason = doc["legal"], doc["graspable"], doc["reason"]
        if not isinstance(legal, bool) or not isinstance(graspable, bool | None):
            raise FormatError(None, "legal or graspable is not a boolean")
        if reason is not None and not isinstance(reason, str):
            raise FormatError(None, "reason is not a string")
        return {"legal": legal, "graspable": graspable, "reason": reason}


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
    from recon.flatfield import read_flat_field  # OpenCV: only for a dataset with frames

    return {
        cam: read_flat_field(frames.dark, frames.flat, size=size)
        for cam, frames in dataset.flat_field.items()
    }


def _flat_field_files(dataset: Dataset) -> dict[str, Path]:
    """The dark and flat frames by role (``flat_field.C1.dark``...), for the provenance."""
    frames = dataset.flat_field or {}
    return {
        f"flat_field.{cam}.{kind}": path
        for cam, f in sorted(frames.items())
        for kind, path in (("dark", f.dark), ("flat", f.flat))
    }


@dataclass(frozen=True)
class DatasetSummary:
    """Counts of a dataset run, and the bonds that had no result because of an error."""

    legal: int
    graspable: int
    illegal: int
    errors: dict[str, str]  # bond id -> error message
    reasons: dict[str, int]  # reason code -> bonds
    resumed: int  # bonds whose current result was kept, not redone
    seconds: float
    path: Path | None  # the summary.json written beside the results (None: it could not be)
    summary_error: str | None = None  # why summary.json could not be written


def detect_dataset(
    dataset_path: str | Path,
    out_dir: str | Path,
    *,
    config: DetectConfig,
    preprocess: PreprocessConfig,
    grasp: GraspParams | None = None,
    calib_path: str | Path | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    overwrite: bool = False,
    prefetch: bool = True,
) -> DatasetSummary:
    """Detect every bond of a dataset into ``out_dir/<id>.json`` and write ``summary.json``.

    With ``grasp`` parameters, each legal bond's grasp is also planned. ``calib_path`` replaces
    the dataset's own calibration (e.g. one solved from its calibration sequence). The bonds
    run through `workbench.executor.run_bonds`: a bond whose result is current (same images,
    calibration file, parameters and code) is kept unless ``overwrite``; results of bonds not
    in the dataset are removed; the rest run on ``workers`` processes or ``scheduler``, each
    decoding the next bond's images on a second thread unless not ``prefetch``.

    A bond whose inputs are bad, that meets an unexpected error (logged with its traceback),
    or whose result cannot be written, gets no result file and is listed with its error in the
    summary; the run goes on. A bad dataset or calibration file, flat-field frames that cannot
    be used, or an ``out_dir`` that cannot be written (`OutputError`), stop the run before
    anything is written.
    """
    start = time.perf_counter()
    dataset = read_dataset(dataset_path)
    calib_file = Path(dataset.calib if calib_path is None else calib_path)
    calib = read_calib(calib_file)
    calib.camera_pair(config.frame)
    flat_field = dataset_flat_field(dataset, calib.image_size)
    flat_files = _flat_field_files(dataset)
    out = check_out_dir(out_dir)
    params = {
        **detect_params(config, preprocess),
        **(config_to_dict(grasp) if grasp is not None else {}),
    }
    outcomes = run_bonds(
        DetectWork(calib, config, preprocess, grasp, flat_field),
        dataset.bonds,
        out,
        stage=STAGE,
        inputs=lambda entry: {**entry.images, "calib": calib_file, **flat_files},
        params=params,
        workers=workers,
        scheduler=scheduler,
        overwrite=overwrite,
        prefetch=prefetch,
        preload=preload.DETECT,
    )
    legal = graspable = illegal = 0
    errors: dict[str, str] = {}
    reasons: dict[str, int] = {}
    for outcome in outcomes:
        if outcome.error is not None:
            errors[outcome.id] = outcome.error
            continue
        s = outcome.summary
        legal += s["legal"]
        graspable += bool(s["graspable"])
        illegal += not s["legal"]
        if s["reason"] is not None:
            reasons[s["reason"]] = reasons.get(s["reason"], 0) + 1
    resumed = sum(o.status == "resumed" for o in outcomes)
    seconds = time.perf_counter() - start
    summary = DetectSummary(
        str(Path(dataset_path)), str(calib.source), legal, graspable, illegal, reasons,
        errors, params, seconds, extra={"resumed": resumed},
    )  # fmt: skip
    summary_path: Path | None = out / "summary.json"
    summary_error = None
    try:
        write_summary(out / "summary.json", summary)
    except OSError as exc:
        summary_error = f"cannot write {out / 'summary.json'}: {exc.strerror or exc}"
        logger.error("%s", summary_error)
        summary_path = None
    return DatasetSummary(
        legal, graspable, illegal, errors, reasons, resumed, seconds, summary_path, summary_error
    )


def check_out_dir(path: str | Path) -> Path:
    """Make sure ``path`` is a folder this process can write in (made if missing).

    Raises
    ------
    OutputError
        ``path`` is a file, cannot be made, or cannot be written in (read-only, full).
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputError(path, "is a file, not a folder; --out needs a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(path, f"cannot make this folder: {exc.strerror or exc}") from None
    try:
        with tempfile.TemporaryFile(dir=path, prefix=".write-check-") as probe:
            probe.write(b"\0" * 4096)
            probe.flush()
            os.fsync(probe.fileno())
    except OSError as exc:
        raise OutputError(path, f"cannot write in this folder: {exc.strerror or exc}") from None
    return path
