"""The detection result ``result.json`` (``fiberbond-detect/1``): reader, writer and stages.

A bond whose inputs are bad (an unreadable image, say) has no result: dataset runs list it
with its error in ``summary.json`` beside the results, so none is skipped silently, and no
result file claims a legality that was never computed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast, get_args

import numpy as np

from recon.io.calib import FRAMES
from recon.io.jsonfile import Doc, write_json
from recon.reasons import ILLEGAL_REASONS, UNGRASPABLE_REASONS, Reason

FORMAT = "fiberbond-detect"
MAJOR = 1
TIMING_KEYS = ("preprocess", "pair", "reconstruct", "grasp", "total")
SLACK_KEYS = ("condition_2_um", "condition_3_um", "condition_4_um", "condition_5_deg")
_REASONS: tuple[str, ...] = get_args(Reason)
_KNOWN = {
    "format", "frame", "legal", "graspable", "reason", "fibers", "bond_point", "grasp",
    "alpha_rad", "params", "timing_s", "stage_move",
}  # fmt: skip


@dataclass(frozen=True)
class DetectResult:
    """One bond's detection result, as ``result.json`` holds it."""

    frame: str
    legal: bool
    graspable: bool | None  # None for a legal bond whose grasp was not planned (--no-grasp)
    reason: Reason | None
    fibers_um: dict[str, np.ndarray] | None  # "A", "B" -> (N, 3) µm in frame
    bond_point_um: np.ndarray | None  # (3,) µm in frame
    grasp: dict[str, Any] | None  # the grasp block of FORMATS.md, validated on read
    alpha_rad: float | None
    params: dict[str, Any]
    timing_s: dict[str, float]  # TIMING_KEYS -> seconds
    stage_move: dict[str, Any] | None = None  # xy_shift_um (2,), alpha_rad; None without an axis
    extra: dict[str, Any] = field(default_factory=dict)  # unknown keys, kept on rewrite
    source: Path | None = None


def write_result(path: str | Path, result: DetectResult) -> Path:
    """Write ``result`` as ``result.json`` atomically."""
    return write_json(path, result_document(result))


def result_document(result: DetectResult) -> dict[str, Any]:
    """``result`` as the JSON object ``result.json`` holds (arrays not yet made lists)."""
    doc: dict[str, Any] = {
        **result.extra,
        "format": f"{FORMAT}/{MAJOR}",
        "frame": result.frame,
        "legal": result.legal,
        "graspable": result.graspable,
        "reason": result.reason,
        "fibers": result.fibers_um,
        "bond_point": result.bond_point_um,
        "grasp": result.grasp,
        "alpha_rad": result.alpha_rad,
        "stage_move": result.stage_move,
        "params": result.params,
        "timing_s": result.timing_s,
    }
    if result.fibers_um is None:
        del doc["fibers"]
    if result.stage_move is None:
        del doc["stage_move"]
    return doc


def read_result(path: str | Path) -> DetectResult:
    """Read and validate ``result.json``; raise `FormatError` naming the key on any fault."""
    doc = Doc.load(path, FORMAT, MAJOR)
    frame = doc.str("frame", choices=FRAMES)
    legal = doc.bool("legal")
    graspable = doc.bool_or_none("graspable")
    reason = (
        None if doc.get("reason") is None else cast(Reason, doc.str("reason", choices=_REASONS))
    )
    if not legal and reason not in ILLEGAL_REASONS:
        raise doc.error(f"an illegal bond needs one of {ILLEGAL_REASONS}", "reason")
    if not legal and graspable is not False:
        raise doc.error("an illegal bond is not graspable: expected false", "graspable")
    if legal and graspable is False and reason not in UNGRASPABLE_REASONS:
        raise doc.error(f"an ungraspable bond needs one of {UNGRASPABLE_REASONS}", "reason")
    if legal and graspable is not False and reason is not None:
        raise doc.error("a graspable (or unplanned) bond has no reason", "reason")
    fibers = None
    if doc.has("fibers"):
        raw = doc.sub("fibers")
        fibers = {name: raw.array(name, (None, 3), min_len=2) for name in ("A", "B")}
    if legal and fibers is None:
        raise doc.error("a legal bond needs its fibres", "fibers")
    bond_point = doc.array("bond_point", (3,)) if doc.has("bond_point") else None
    grasp = _check_grasp(doc.sub("grasp")) if doc.has("grasp") else None
    if legal and bond_point is None:
        raise doc.error("a legal bond needs its bond point", "bond_point")
    if graspable and grasp is None:
        raise doc.error("a graspable bond needs its grasp", "grasp")
    if not graspable and grasp is not None:
        raise doc.error("only a graspable bond has a grasp: expected null", "grasp")
    alpha = doc.number("alpha_rad") if doc.has("alpha_rad") else None
    if graspable and alpha is None:
        raise doc.error("a graspable bond needs its stage turn", "alpha_rad")
    stage_move = None
    if doc.has("stage_move"):
        if grasp is None:
            raise doc.error("only a planned grasp has a stage move: expected none", "stage_move")
        stage_move = _check_stage_move(doc.sub("stage_move"), alpha)
    if grasp is not None and (stage_move is None) != ("after_turn" not in grasp):
        missing = "stage_move" if stage_move is None else "grasp.after_turn"
        raise doc.error("stage_move and grasp.after_turn come together", missing)
    timing = doc.sub("timing_s")
    return DetectResult(
        frame=frame,
        legal=legal,
        graspable=graspable,
        reason=reason,
        fibers_um=fibers,
        bond_point_um=bond_point,
        grasp=grasp,
        alpha_rad=alpha,
        params=dict(doc.sub("params").value),
        timing_s={k: timing.number(k) for k in TIMING_KEYS},
        stage_move=stage_move,
        extra=doc.extra(_KNOWN),
        source=doc.path,
    )


def _check_grasp(grasp: Doc) -> dict[str, Any]:
    """Validate the grasp block's keys and shapes; return it with arrays for the points."""
    out = dict(grasp.value)
    out["primary_fiber"] = grasp.str("primary_fiber", choices=("A", "B"))
    out["primary"] = grasp.array("primary", (2, 3))
    out["secondary"] = grasp.array("secondary", (3,))
    out["beta_deg"] = grasp.array("beta_deg", (3,))
    out["summed_distance_um"] = grasp.number("summed_distance_um")
    if grasp.has("slack"):
        slack = grasp.sub("slack")
        out["slack"] = {k: slack.number(k) for k in SLACK_KEYS}
    out.pop("after_turn", None)
    if grasp.has("after_turn"):
        after = grasp.sub("after_turn")
        out["after_turn"] = {
            "primary": after.array("primary", (2, 3)),
            "secondary": after.array("secondary", (3,)),
            "bond_point": after.array("bond_point", (3,)),
        }
    targets = grasp.sub("targets") if grasp.has("targets") else None
    if targets is not None and targets.value and "after_turn" not in out:
        raise grasp.error("targets are computed from grasp.after_turn, which is missing", "targets")
    out["targets"] = (
        {}
        if targets is None
        else {f: targets.array(f, (3,)) for f in targets.names(FRAMES, what="frame")}
    )
    return out


def _check_stage_move(move: Doc, alpha_rad: float | None) -> dict[str, Any]:
    """Validate ``stage_move``; its turn must be the result's ``alpha_rad``."""
    alpha = move.number("alpha_rad")
    if alpha_rad is None or alpha != alpha_rad:
        raise move.error(f"expected the result's alpha_rad {alpha_rad}, got {alpha}", "alpha_rad")
    return {**move.value, "xy_shift_um": move.array("xy_shift_um", (2,)), "alpha_rad": alpha}
