"""One bond of a study: detect, plan, measure its morphology and, with truth, its errors.

`StudyWork` is the per-bond work the study gives the bond executor (`workbench.executor`):
it decodes the bond's images, runs the detection and the grasp plan as ``detect`` does, and
returns the bond's ``result.json`` document with its table row under ``study_row``. With a
`StudyCrosscheck`, a legal bond with a sweep is also cross-checked against its multi-view
reconstruction (`workbench.crosscheck`), its outputs written to ``<crosscheck dir>/<id>/``
and ``suspect`` and the disagreement put in the row. It pickles, so the same work runs in
this process, in local workers or on Dask.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from grasp.params import GraspParams
from grasp.plan import plan_grasp
from recon.detect import Detection, detect_bond
from recon.errors import FormatError, InputError
from recon.io.calib import Calibration
from recon.io.config import config_to_dict
from recon.io.dataset import BondEntry
from recon.io.result import DetectResult, result_document
from recon.io.truth import Truth, read_truth
from recon.multiview.reconstruct import MultiviewConfig
from recon.params import DetectConfig, PreprocessConfig, detect_params
from recon.polyline import match_to_truth
from recon.preprocess import background_distance
from workbench.crosscheck import SUSPECT_UM, NoMultiview, crosscheck_bond
from workbench.detect_stage import read_pair
from workbench.evaluate import grasp_valid_on_truth
from workbench.result import result_from_detection
from workbench.study.morphology import Widths, bond_morphology, fiber_widths, width_samples_um
from workbench.study.table import NAMES

logger = logging.getLogger("fiberbond.study")

ROW_KEY = "study_row"
"""The key of a study's result document holding the bond's table row."""
TIMING_COLUMNS = {
    "preprocess": "preprocess_s",
    "pair": "pair_s",
    "reconstruct": "reconstruct_s",
    "grasp": "grasp_s",
    "total": "total_s",
}
# Morphology columns compared with the truth's, as (column, error column).
TRUTH_ERRORS = (
    ("fiber_a_length_um", "fiber_a_length_err_um"),
    ("fiber_b_length_um", "fiber_b_length_err_um"),
    ("fiber_a_width_um", "fiber_a_width_err_um"),
    ("fiber_b_width_um", "fiber_b_width_err_um"),
    ("fiber_a_curl", "fiber_a_curl_err"),
    ("fiber_b_curl", "fiber_b_curl_err"),
    ("crossing_angle_deg", "crossing_angle_err_deg"),
    ("bond_height_um", "bond_height_err_um"),
)


@dataclass(frozen=True)
class StudyCrosscheck:
    """``study --crosscheck``: the multi-view settings and where the cross-checks go."""

    config: MultiviewConfig
    out_dir: Path  # a bond's crosscheck outputs go to out_dir/<id>/ (as `crosscheck --out`)
    threshold_um: float = SUSPECT_UM
    """Grasp-point or bond-point disagreement beyond which a bond is suspect (µm)."""


@dataclass(frozen=True)
class StudyWork:
    """The study's work on one bond, for `workbench.executor.run_bonds`."""

    calib: Calibration
    config: DetectConfig
    preprocess: PreprocessConfig
    grasp: GraspParams
    crosscheck: StudyCrosscheck | None = None

    def load(self, entry: BondEntry) -> tuple[np.ndarray, np.ndarray]:
        """Decode the bond's two images."""
        return read_pair(entry.images["C1"], entry.images["C2"], self.calib)

    def compute(self, entry: BondEntry, loaded: tuple[np.ndarray, np.ndarray]) -> dict[str, Any]:
        """Detect, plan and measure the bond: its result document with its row."""
        result, detection = self._detect(entry, loaded)
        row = result_row(entry.id, result, detection, self.calib, self.preprocess)
        if entry.truth is not None:
            row.update(truth_columns(result, row, read_truth(entry.truth)))
        if self.crosscheck is not None and entry.sweep is not None:
            row.update(crosscheck_columns(entry, result, self.preprocess, self.crosscheck))
        return {**result_document(result), ROW_KEY: row}

    def summarise(self, doc: Mapping[str, Any]) -> dict[str, Any]:
        """The bond's table row from its result document."""
        row = doc[ROW_KEY]
        if not isinstance(row, dict) or not set(row) <= set(NAMES):
            raise FormatError(None, f"{ROW_KEY} is not a row of the study table")
        return {"row": row}

    def _detect(
        self, entry: BondEntry, images: tuple[np.ndarray, np.ndarray]
    ) -> tuple[DetectResult, Detection]:
        try:
            detection = detect_bond(images[0], images[1], self.calib, self.config,
                                    self.preprocess)  # fmt: skip
        except InputError as exc:
            if exc.path is None:
                raise InputError(entry.images["C1"], exc.detail, key=exc.key) from None
            raise
        params = {**detect_params(self.config, self.preprocess), **config_to_dict(self.grasp)}
        if detection.fibers is None:
            return result_from_detection(detection, params), detection
        start = time.perf_counter()
        plan = plan_grasp(detection.fibers, self.grasp, self.calib)
        grasp_s = time.perf_counter() - start
        return result_from_detection(detection, params, plan, grasp_s), detection


def result_row(
    bond_id: str,
    result: DetectResult,
    detection: Detection,
    calib: Calibration,
    preprocess: PreprocessConfig,
) -> dict[str, Any]:
    """The table row of a detected bond: outcome, morphology, plan, thresholds, timings."""
    row: dict[str, Any] = {
        "id": bond_id,
        "legal": result.legal,
        "graspable": result.graspable,
        "reason": result.reason,
        "error": None,
    }
    thresholds = [view.threshold_dn for view in detection.views]
    row["T_star"] = thresholds[0] if thresholds else None
    row["T_star_c2"] = thresholds[1] if len(thresholds) > 1 else None
    if result.fibers_um is not None and result.bond_point_um is not None:
        row.update(
            asdict(
                bond_morphology(result.fibers_um["A"], result.fibers_um["B"], result.bond_point_um)
            )
        )
        row.update(asdict(bond_widths(detection, calib, preprocess)))
    grasp = result.grasp
    if grasp is not None:
        row["summed_distance_um"] = float(grasp["summed_distance_um"])
        for i, beta in enumerate(np.asarray(grasp["beta_deg"]).tolist(), start=1):
            row[f"beta{i}_deg"] = float(beta)
        for key, value in (grasp.get("slack") or {}).items():
            row[f"slack_{key}"] = float(value)
    if result.alpha_rad is not None:
        row["alpha_deg"] = float(np.degrees(result.alpha_rad))
    for key, column in TIMING_COLUMNS.items():
        row[column] = float(result.timing_s[key])
    return row


def crosscheck_columns(
    entry: BondEntry, result: DetectResult, preprocess: PreprocessConfig, settings: StudyCrosscheck
) -> dict[str, Any]:
    """The cross-check columns of a bond with a sweep; none when the stereo found no bond.

    A sweep whose views show the bond too rarely for a reconstruction gives
    ``crosscheck_error`` (the study goes on); a bad sweep file or image fails the bond.
    """
    if entry.sweep is None or not result.legal or result.fibers_um is None:
        return {}
    try:
        _, check = crosscheck_bond(
            entry.sweep, result, settings.out_dir / entry.id, preprocess=preprocess,
            config=settings.config, threshold_um=settings.threshold_um,
            stereo_label=f"results/{entry.id}.json",
        )  # fmt: skip
    except NoMultiview as exc:
        return {"crosscheck_error": str(exc)}
    return {
        "crosscheck_suspect": check.suspect,
        "crosscheck_mean_um": check.stereo_vs_multiview_mean_um,
        "crosscheck_hausdorff_um": check.stereo_vs_multiview_hausdorff_um,
        "crosscheck_grasp_point_um": check.max_grasp_point_disagreement_um,
        "crosscheck_bond_point_um": check.bond_point_disagreement_um,
        "bond_height_multiview_um": check.bond_height_multiview_um,
        "multiview_vs_truth_median_um": check.multiview_vs_truth_median_um,
    }


def bond_widths(detection: Detection, calib: Calibration, preprocess: PreprocessConfig) -> Widths:
    """Width samples of A and B pooled over both views (C1's F is A; C2's partners of F, F')."""
    views = detection.views
    pairs: list[tuple[np.ndarray, tuple[np.ndarray, np.ndarray], float]] = []
    if views and views[0].bond is not None:
        pairs.append((views[0].binary, views[0].bond.fibers_px, calib.pixel_size_um("C1")))
    if len(views) > 1 and detection.pairing is not None and detection.pairing.fibers_c2_px:
        pairs.append((views[1].binary, detection.pairing.fibers_c2_px, calib.pixel_size_um("C2")))
    samples: tuple[list[np.ndarray], list[np.ndarray]] = ([], [])
    for binary, (fa, fb), pixel_um in pairs:
        clear = preprocess.W_um
        distance = background_distance(binary)
        samples[0].append(
            width_samples_um(distance, fa, fb, pixel_size_um=pixel_um, clear_um=clear)
        )
        samples[1].append(
            width_samples_um(distance, fb, fa, pixel_size_um=pixel_um, clear_um=clear)
        )
    return fiber_widths(
        np.concatenate([np.empty(0), *samples[0]]), np.concatenate([np.empty(0), *samples[1]])
    )


def truth_columns(result: DetectResult, row: dict[str, Any], truth: Truth) -> dict[str, Any]:
    """The truth's legality and graspability and, for a bond legal in both, the errors.

    Errors are measured minus true, with the result's fibres named after the true ones
    (`recon.polyline.match_to_truth`, as the evaluation names them); the true morphology is
    `bond_morphology` of the true centrelines and the true widths are the truth's
    ``width_um``.
    """
    if result.frame != truth.frame:
        raise InputError(
            truth.source,
            f"truth frame {truth.frame} is not the result's {result.frame}",
            key="frame",
        )
    out: dict[str, Any] = {
        "case": truth.case,
        "truth_legal": truth.legal,
        "truth_graspable": truth.graspable,
    }
    if not (truth.legal and result.legal and result.fibers_um is not None):
        return out
    true_lines = {name: truth.fibers[name].centerline_um for name in ("A", "B")}
    match = match_to_truth(result.fibers_um, true_lines)
    names = match.names
    true_m = bond_morphology(true_lines[names["A"]], true_lines[names["B"]], truth.bond_point_um)
    expected = asdict(true_m) | {
        "fiber_a_width_um": truth.fibers[names["A"]].width_um,
        "fiber_b_width_um": truth.fibers[names["B"]].width_um,
    }
    for column, error in TRUTH_ERRORS:
        if row.get(column) is not None:
            out[error] = float(row[column] - expected[column])
    out["fiber_dist_um"] = 0.5 * (match.distance_um["A"] + match.distance_um["B"])
    if result.bond_point_um is not None:
        out["bond_point_err_um"] = float(np.linalg.norm(result.bond_point_um - truth.bond_point_um))
    if result.graspable:
        out["grasp_valid"] = grasp_valid_on_truth(result, truth)
    return out
