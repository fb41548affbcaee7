"""Score detection results against a dataset's ground truth: legality, 3D accuracy, grasps.

Per bond with truth: legal agreement (result ``legal`` == truth ``legal``; a missing result
counts as illegal). For bonds legal in both: the symmetric mean distance of each reconstructed
fibre to its true centreline (the mean of the two one-sided mean distances, the polylines
sampled every 0.5 µm; the A/B naming is `recon.polyline.match_to_truth`, the cheaper of the two
assignments, and the grasp check below uses the same naming), averaged over the two fibres, and
the bond point error. Coverage is the share of truly legal bonds with both fibres reconstructed.
Where the truth has ``graspable``: graspable agreement, and for every plan called graspable its
validity on the true centrelines (`grasp.validate.check_on_truth`: points within 15 µm of the
fibre they claim, primaries on opposite sides of the true bond point, every condition within
10 µm / 2 degrees). Where a plan has its stage move and gripper targets, the move is applied to the
true fibres (`grasp.align.apply_stage_move`, about the dataset calibration's stage axis) and
each target's jaw centre (target plus tool offset, in its gripper's frame) is measured against
the true fibre it should close on: ``target_on_fiber_um``, the largest of the three distances.
Recall is the share of truly graspable bonds (the literal conditions on the truth) with a plan;
``graspable_turned_away`` counts those reconstructed legal but refused, mostly by the margin.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from grasp.align import apply_stage_move
from grasp.params import THRESHOLD_KEYS, GraspParams
from grasp.transfer import stage_axis_um, transfer_points
from grasp.validate import check_on_truth
from recon.errors import InputError
from recon.io.calib import Calibration, read_calib
from recon.io.dataset import read_dataset
from recon.io.result import DetectResult, read_result
from recon.io.truth import Truth, read_truth
from recon.polyline import match_to_truth, polyline_distance_um


def score_bond(result: DetectResult, true_a: np.ndarray, true_b: np.ndarray) -> tuple[float, ...]:
    """(fibre distance µm, distance of A, of B) under the naming of `match_to_truth`."""
    if result.fibers_um is None:
        raise ValueError("result has no fibres")
    match = match_to_truth(result.fibers_um, {"A": true_a, "B": true_b})
    a, b = match.distance_um["A"], match.distance_um["B"]
    return (0.5 * (a + b), a, b)


def grasp_valid_on_truth(result: DetectResult, truth: Truth) -> bool:
    """Check a graspable result's plan against the true centrelines (see the module docstring)."""
    if result.grasp is None or result.fibers_um is None:
        raise ValueError("result has no grasp plan")
    true = {name: truth.fibers[name].centerline_um for name in ("A", "B")}
    claimed = match_to_truth(result.fibers_um, true).names[result.grasp["primary_fiber"]]
    params = GraspParams(**{k: result.params[k] for k in THRESHOLD_KEYS if k in result.params})
    check = check_on_truth(
        np.asarray(result.grasp["primary"]),
        np.asarray(result.grasp["secondary"]),
        claimed,
        true,
        truth.bond_point_um,
        params,
    )
    return check.valid


def targets_on_truth_um(result: DetectResult, truth: Truth, calib: Calibration) -> float | None:
    """Largest distance of a target's jaw centre to its true fibre after the stage move, µm.

    None when the plan has no stage move or targets, or the calibration has no stage axis.
    """
    if result.grasp is None or result.fibers_um is None or result.stage_move is None:
        return None
    targets = result.grasp.get("targets") or {}
    if not targets or calib.stage is None:
        return None
    true = {name: truth.fibers[name].centerline_um for name in ("A", "B")}
    primary = match_to_truth(result.fibers_um, true).names[result.grasp["primary_fiber"]]
    secondary = "B" if primary == "A" else "A"
    point, direction = stage_axis_um(calib, "N")
    worst = 0.0
    for frame, target in targets.items():
        fibre = true[secondary if frame == "W" else primary]
        moved = apply_stage_move(
            transfer_points(calib, fibre, truth.frame, "N"),
            result.stage_move["xy_shift_um"],
            result.stage_move["alpha_rad"],
            point,
            direction,
        )
        jaw = np.asarray(target) + calib.tool_offset_um(frame)
        on_fibre = polyline_distance_um(jaw, transfer_points(calib, moved, "N", frame))[0]
        worst = max(worst, float(on_fibre))
    return worst


def evaluate_results(dataset_path: str | Path, results_dir: str | Path) -> dict[str, Any]:
    """Score every bond of the dataset that has a truth file; return the summary and rows."""
    dataset = read_dataset(dataset_path)
    calib = read_calib(dataset.calib)
    results_dir = Path(results_dir)
    rows = []
    for entry in dataset.bonds:
        if entry.truth is None:
            continue
        truth = read_truth(entry.truth)
        rows.append(_score_entry(entry.id, truth, results_dir / f"{entry.id}.json", calib))
    return {
        "dataset": str(dataset_path),
        "results": str(results_dir),
        "summary": _summary(rows),
        "bonds": rows,
    }


def _score_entry(bond_id: str, truth: Truth, path: Path, calib: Calibration) -> dict[str, Any]:
    row: dict[str, Any] = {
        "id": bond_id,
        "case": truth.case,
        "truth_legal": truth.legal,
        "truth_graspable": truth.graspable,
    }
    if not path.is_file():
        row.update(legal=False, graspable=False, reason=None, missing=True)
        return row
    result = read_result(path)
    if result.frame != truth.frame:
        raise InputError(path, f"result frame {result.frame} is not the truth's {truth.frame}")
    row.update(
        legal=result.legal,
        graspable=result.graspable,
        reason=result.reason,
        seconds=result.timing_s["total"],
    )
    if truth.legal and result.legal and result.fibers_um is not None:
        dist, da, db = score_bond(
            result, truth.fibers["A"].centerline_um, truth.fibers["B"].centerline_um
        )
        row.update(fiber_dist_um=dist, fiber_a_um=da, fiber_b_um=db)
        if result.bond_point_um is not None:
            row["bond_point_err_um"] = float(
                np.linalg.norm(result.bond_point_um - truth.bond_point_um)
            )
    if result.graspable and truth.legal:
        row["grasp_valid"] = grasp_valid_on_truth(result, truth)
        on_fibre = targets_on_truth_um(result, truth, calib)
        if on_fibre is not None:
            row["target_on_fiber_um"] = on_fibre
    return row


def _summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    n = len(rows)
    legal_truth = [r for r in rows if r["truth_legal"]]
    covered = [r for r in legal_truth if "fiber_dist_um" in r]
    dist = np.array([r["fiber_dist_um"] for r in covered])
    bond = np.array([r["bond_point_err_um"] for r in covered if "bond_point_err_um" in r])
    secs = np.array([r["seconds"] for r in rows if "seconds" in r])
    graded = [
        r for r in legal_truth if r["truth_graspable"] is not None and r["graspable"] is not None
    ]
    planned = [r for r in rows if "grasp_valid" in r]
    truly = [r for r in legal_truth if r["truth_graspable"]]
    jaws = np.array([r["target_on_fiber_um"] for r in rows if "target_on_fiber_um" in r])

    def q(values: np.ndarray, p: float) -> float | None:
        return float(np.percentile(values, p)) if values.size else None

    def share(part: int, whole: int) -> float | None:
        return part / whole if whole else None

    return {
        "bonds": n,
        "legal_agreement": share(sum(r["legal"] == r["truth_legal"] for r in rows), n),
        "false_legal": sum(r["legal"] and not r["truth_legal"] for r in rows),
        "false_illegal": sum(r["truth_legal"] and not r["legal"] for r in rows),
        "missing_results": sum(r.get("missing", False) for r in rows),
        "coverage": share(len(covered), len(legal_truth)),
        "fiber_dist_um_median": q(dist, 50),
        "fiber_dist_um_p90": q(dist, 90),
        "bond_point_err_um_median": q(bond, 50),
        "bond_point_err_um_p90": q(bond, 90),
        "graspable_agreement": share(
            sum(r["graspable"] == r["truth_graspable"] for r in graded), len(graded)
        ),
        "grasp_validity": share(sum(r["grasp_valid"] for r in planned), len(planned)),
        "graspable_recall": share(sum(bool(r["graspable"]) for r in truly), len(truly)),
        "graspable_turned_away": sum(r["legal"] and r["graspable"] is False for r in truly),
        "targets_checked": int(jaws.size),
        "target_on_fiber_um_median": q(jaws, 50),
        "target_on_fiber_um_p90": q(jaws, 90),
        "yield_truth": share(sum(bool(r["truth_graspable"]) for r in rows), n),
        "yield_detected": share(sum(bool(r["graspable"]) for r in rows), n),
        "seconds_median": q(secs, 50),
        "seconds_max": q(secs, 100),
    }


def format_report(report: dict[str, Any]) -> str:
    """The per-bond table and the summary as text."""
    head = ["id", "case", "truth", "got", "reason", "dist", "A", "B", "bond", "grasp"]
    lines = [
        f"{head[0]:8} {head[1]:12} {head[2]:>5} {head[3]:>5} {head[4]:24} "
        + " ".join(f"{h:>6}" for h in head[5:9])
        + f" {head[9]:>9}"
    ]
    for r in report["bonds"]:

        def f(key: str, row: dict[str, Any] = r) -> str:
            return f"{row[key]:6.1f}" if key in row else f"{'-':>6}"

        truth_grasp = {True: "G", False: "u", None: "-"}[r["truth_graspable"]]
        got_grasp = {True: "G", False: "u", None: "-"}[r["graspable"]]
        valid = {True: " ok", False: " BAD"}.get(r.get("grasp_valid"), "")
        reason = r.get("reason") or ("no result" if r.get("missing") else "-")
        lines.append(
            f"{r['id']:8} {r['case'] or '-':12} {r['truth_legal']!s:>5} {r['legal']!s:>5} "
            f"{reason:24} {f('fiber_dist_um')} {f('fiber_a_um')} {f('fiber_b_um')} "
            f"{f('bond_point_err_um')} {truth_grasp + '/' + got_grasp + valid:>9}"
        )
    lines.append("")
    for key, value in report["summary"].items():
        lines.append(f"{key:26} {round(value, 3) if isinstance(value, float) else value}")
    return "\n".join(lines)
