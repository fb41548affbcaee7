"""The detection result ``result.json`` (``fiberbond-detect/1``): reader, writer and stages.

A bond whose inputs are bad (an unreadable image, say) has no result: dataset runs list it
with its error in ``summary.json`` beside the results, so none is skipped silently, and no
result file claims a legality that was never computed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, get_args

import numpy as np

from recon.errors import FormatError
from recon.io.calib import FRAMES
from recon.io.jsonfile import (
    as_array,
    as_bool_or_none,
    as_number,
    as_str,
    check_format,
    load_json,
    require,
    write_json,
)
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
    path = Path(path)
    doc = load_json(path)
    check_format(doc, FORMAT, MAJOR, path)
    frame = as_str(require(doc, "frame", path), path, "frame")
    if frame not in FRAMES:
        raise FormatError(path, f"expected one of {FRAMES}, got {frame!r}", key="frame")
    legal = as_bool_or_none(require(doc, "legal", path), path, "legal")
    graspable = as_bool_or_none(require(doc, "graspable", path), path, "graspable")
    if legal is None:
        raise FormatError(path, "expected true or false", key="legal")
    reason = require(doc, "reason", path)
    if reason is not None and reason not in _REASONS:
        raise FormatError(path, f"unknown reason {reason!r}; expected one of {_REASONS}",
                          key="reason")  # fmt: skip
    if not legal and reason not in ILLEGAL_REASONS:
        raise FormatError(path, f"an illegal bond needs one of {ILLEGAL_REASONS}", key="reason")
    if not legal and graspable is not False:
        raise FormatError(path, "an illegal bond is not graspable: expected false",
                          key="graspable")  # fmt: skip
    if legal and graspable is False and reason not in UNGRASPABLE_REASONS:
        raise FormatError(path, f"an ungraspable bond needs one of {UNGRASPABLE_REASONS}",
                          key="reason")  # fmt: skip
    if legal and graspable is not False and reason is not None:
        raise FormatError(path, "a graspable (or unplanned) bond has no reason", key="reason")
    fibers = None
    if doc.get("fibers") is not None:
        raw = doc["fibers"]
        if not isinstance(raw, dict):
            raise FormatError(path, "expected an object of fibres", key="fibers")
        fibers = {}
        for name in ("A", "B"):
            value = as_array(require(raw, name, path, prefix="fibers."), (None, 3), path,
                             f"fibers.{name}")  # fmt: skip
            if len(value) < 2:
                raise FormatError(path, "expected at least two points", key=f"fibers.{name}")
            fibers[name] = value
    if legal and fibers is None:
        raise FormatError(path, "a legal bond needs its fibres", key="fibers")
    bond_point = doc.get("bond_point")
    if bond_point is not None:
        bond_point = as_array(bond_point, (3,), path, "bond_point")
    grasp = doc.get("grasp")
    if grasp is not None:
        grasp = _check_grasp(grasp, path)
    if legal and bond_point is None:
        raise FormatError(path, "a legal bond needs its bond point", key="bond_point")
    if graspable and grasp is None:
        raise FormatError(path, "a graspable bond needs its grasp", key="grasp")
    if not graspable and grasp is not None:
        raise FormatError(path, "only a graspable bond has a grasp: expected null", key="grasp")
    alpha = doc.get("alpha_rad")
    alpha = None if alpha is None else as_number(alpha, path, "alpha_rad")
    if graspable and alpha is None:
        raise FormatError(path, "a graspable bond needs its stage turn", key="alpha_rad")
    stage_move = doc.get("stage_move")
    if stage_move is not None and grasp is None:
        raise FormatError(path, "only a planned grasp has a stage move: expected none",
                          key="stage_move")  # fmt: skip
    if stage_move is not None:
        stage_move = _check_stage_move(stage_move, alpha, path)
    if grasp is not None and (stage_move is None) != ("after_turn" not in grasp):
        missing = "stage_move" if stage_move is None else "grasp.after_turn"
        raise FormatError(path, "stage_move and grasp.after_turn come together", key=missing)
    params = require(doc, "params", path)
    if not isinstance(params, dict):
        raise FormatError(path, "expected an object", key="params")
    raw_timing = require(doc, "timing_s", path)
    timing = {
        k: as_number(require(raw_timing, k, path, prefix="timing_s."), path, f"timing_s.{k}")
        for k in TIMING_KEYS
    }
    return DetectResult(
        frame=frame,
        legal=legal,
        graspable=graspable,
        reason=reason,
        fibers_um=fibers,
        bond_point_um=bond_point,
        grasp=grasp,
        alpha_rad=alpha,
        params=params,
        timing_s=timing,
        stage_move=stage_move,
        extra={k: v for k, v in doc.items() if k not in _KNOWN},
        source=path,
    )


def _check_grasp(grasp: Any, path: Path) -> dict[str, Any]:
    """Validate the grasp block's keys and shapes; return it with arrays for the points."""
    if not isinstance(grasp, dict):
        raise FormatError(path, "expected an object or null", key="grasp")
    fiber = require(grasp, "primary_fiber", path, prefix="grasp.")
    if fiber not in ("A", "B"):
        raise FormatError(path, f"expected 'A' or 'B', got {fiber!r}", key="grasp.primary_fiber")
    out = dict(grasp)
    out["primary"] = as_array(require(grasp, "primary", path, prefix="grasp."), (2, 3), path,
                              "grasp.primary")  # fmt: skip
    out["secondary"] = as_array(require(grasp, "secondary", path, prefix="grasp."), (3,), path,
                                "grasp.secondary")  # fmt: skip
    out["beta_deg"] = as_array(require(grasp, "beta_deg", path, prefix="grasp."), (3,), path,
                               "grasp.beta_deg")  # fmt: skip
    out["summed_distance_um"] = as_number(
        require(grasp, "summed_distance_um", path, prefix="grasp."), path,
        "grasp.summed_distance_um",
    )  # fmt: skip
    slack = grasp.get("slack")
    if slack is not None:
        if not isinstance(slack, dict):
            raise FormatError(path, "expected an object", key="grasp.slack")
        out["slack"] = {k: as_number(require(slack, k, path, prefix="grasp.slack."), path,
                                     f"grasp.slack.{k}") for k in SLACK_KEYS}  # fmt: skip
    after = grasp.get("after_turn")
    if after is not None:
        if not isinstance(after, dict):
            raise FormatError(path, "expected an object", key="grasp.after_turn")
        prefix = "grasp.after_turn."
        out["after_turn"] = {
            "primary": as_array(require(after, "primary", path, prefix=prefix), (2, 3), path,
                                prefix + "primary"),
            "secondary": as_array(require(after, "secondary", path, prefix=prefix), (3,), path,
                                  prefix + "secondary"),
            "bond_point": as_array(require(after, "bond_point", path, prefix=prefix), (3,), path,
                                   prefix + "bond_point"),
        }  # fmt: skip
    else:
        out.pop("after_turn", None)
    targets = grasp.get("targets") or {}
    if targets and after is None:
        raise FormatError(path, "targets are computed from grasp.after_turn, which is missing",
                          key="grasp.targets")  # fmt: skip
    if not isinstance(targets, dict):
        raise FormatError(path, "expected an object of frames", key="grasp.targets")
    for frame in targets:
        if frame not in FRAMES:
            raise FormatError(path, f"unknown frame; expected one of {FRAMES}",
                              key=f"grasp.targets.{frame}")  # fmt: skip
    out["targets"] = {f: as_array(v, (3,), path, f"grasp.targets.{f}") for f, v in targets.items()}
    return out


def _check_stage_move(move: Any, alpha_rad: float | None, path: Path) -> dict[str, Any]:
    """Validate ``stage_move``; its turn must be the result's ``alpha_rad``."""
    if not isinstance(move, dict):
        raise FormatError(path, "expected an object or null", key="stage_move")
    shift = as_array(require(move, "xy_shift_um", path, prefix="stage_move."), (2,), path,
                     "stage_move.xy_shift_um")  # fmt: skip
    alpha = as_number(require(move, "alpha_rad", path, prefix="stage_move."), path,
                      "stage_move.alpha_rad")  # fmt: skip
    if alpha_rad is None or alpha != alpha_rad:
        raise FormatError(path, f"expected the result's alpha_rad {alpha_rad}, got {alpha}",
                          key="stage_move.alpha_rad")  # fmt: skip
    return {**move, "xy_shift_um": shift, "alpha_rad": alpha}
