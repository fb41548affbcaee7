"""A detection and its grasp plan as the ``fiberbond-detect/1`` result (see recon.io.result)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from grasp.plan import GraspResult, grasp_to_json, stage_move_to_json
from recon.detect import Detection
from recon.io.result import TIMING_KEYS, DetectResult


def result_from_detection(
    detection: Detection,
    params: Mapping[str, Any],
    plan: GraspResult | None = None,
    grasp_s: float = 0.0,
) -> DetectResult:
    """The result of a detection and, if given, of the grasp plan made on its fibres."""
    timing = {k: float(detection.timing_s.get(k, 0.0)) for k in TIMING_KEYS}
    timing["grasp"] = grasp_s
    timing["total"] += grasp_s
    fibers = detection.fibers
    return DetectResult(
        frame=detection.frame,
        legal=detection.legal,
        graspable=(None if detection.legal else False) if plan is None else plan.graspable,
        reason=detection.reason if plan is None else plan.reason,
        fibers_um=None if fibers is None else {"A": fibers.fiber_a_um, "B": fibers.fiber_b_um},
        bond_point_um=None if fibers is None else fibers.bond_point_um,
        grasp=None if plan is None else grasp_to_json(plan),
        alpha_rad=None if plan is None else plan.alpha_rad,
        params=dict(params),
        timing_s=timing,
        stage_move=None if plan is None else stage_move_to_json(plan),
    )
