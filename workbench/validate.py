"""Validation experiments: the run on every bond of a dataset, a table, and a summary.

Each bond's run writes ``DIR/runs/<id>/log.jsonl`` (with its images and detections); the grasp
errors are computed from each log alone (`workbench.logcheck`), the measured bond strength is
the pull analysis's peak force beside the simulator's drawn breaking force (the bond's before
the run: a re-gripped bond's measurement is flagged when it is more than 5 % off).
``DIR/summary.json`` holds ``n_bonds``, ``n_graspable`` (bonds the run judged graspable),
``n_broken``, ``success_rate_graspable`` (broken over judged graspable, after any re-grip),
``first_attempt_success_rate`` (broken at the first closing: the paper's protocol),
``median_time_per_test_s`` (simulated seconds from the first image to the end of the pull,
median over the bonds judged graspable), and more (docs/formats.md).
"""

from __future__ import annotations

import logging
import statistics
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from grasp.params import GraspParams
from recon.io.calib import read_calib
from recon.io.dataset import read_dataset
from recon.io.jsonfile import write_json
from recon.io.runlog import read_run_log
from recon.io.truth import read_truth
from workbench.logcheck import closings, jaw_errors
from workbench.run import PHASES, Motion, rig_grasp_params
from workbench.simrig.session import SimSettings, run_simulated

logger = logging.getLogger("fiberbond.validate")

SUMMARY_FORMAT = "fiberbond-validate-summary/1"
PAPER = {"success_rate_graspable": 0.8, "time_per_test_s": [10.0, 15.0]}
"""Section V of the paper: 4 of 5 graspable bonds broken, 10-15 s per test."""
JAW_TOLERANCE_UM = 15.0
STRENGTH_TOLERANCE = 0.05
"""Largest relative error of a measured bond strength the issue accepts; a re-gripped bond's
measurement beyond it is flagged (the slipped pull may have changed the bond)."""


@dataclass(frozen=True)
class BondRow:
    """One bond's line of the table."""

    bond: str
    outcome: str
    phases_s: dict[str, float]
    test_s: float | None
    jaw_error_um: dict[str, float] | None
    strength_mN: float | None  # measured (peak of the pull curve)
    true_strength_mN: float | None  # the simulator's breaking force
    detail: str
    truth_graspable: bool | None = None  # truth.json's answer: the paper's conditions, true fibres
    grips: dict[str, dict[str, Any]] | None = None  # the simulator's account of each closing
    calibration_error: dict[str, Any] | None = None  # the run's calibration against the truth
    attempts: tuple[dict[str, Any], ...] = ()  # per closing: attempt, outcome, peak_mN (log's)
    first_grips: dict[str, dict[str, Any]] | None = None  # the simulator's, first closing
    closing_jaw_worst_um: tuple[float, ...] = ()  # per closing, the largest jaw error (log's)

    @property
    def first_outcome(self) -> str:
        """The first closing's outcome (the paper's protocol)."""
        return self.attempts[0]["outcome"] if self.attempts else self.outcome

    @property
    def regripped(self) -> bool:
        """Whether the run grasped the bond more than once."""
        return len(self.attempts) > 1

    @property
    def preload_mN(self) -> float | None:
        """The largest peak an earlier, slipped pull put on the bond (None if not re-gripped)."""
        return max(a["peak_mN"] for a in self.attempts[:-1]) if self.regripped else None

    @property
    def strength_error(self) -> float | None:
        """|measured - simulated| / simulated of a broken bond."""
        if self.strength_mN is None or not self.true_strength_mN:
            return None
        return abs(self.strength_mN - self.true_strength_mN) / self.true_strength_mN

    @property
    def strength_flagged(self) -> bool:
        """A re-gripped bond whose measured strength is beyond `STRENGTH_TOLERANCE`."""
        error = self.strength_error
        return self.regripped and error is not None and error > STRENGTH_TOLERANCE

    @property
    def cause(self) -> str:
        """Why a judged-graspable run did not break its bond, from the simulator's account."""
        if self.outcome in ("broken", "ungraspable"):
            return ""
        if self.grips is None:
            return self.detail
        empty = [g for g, grip in self.grips.items() if grip["held"] is None]
        pinched = [g for g, grip in self.grips.items() if grip["pinched"]]
        if empty or pinched:
            parts = [f"{g} held nothing" for g in empty] + [f"{g} pinched a second fibre"
                                                             for g in pinched]  # fmt: skip
            return "; ".join(parts)
        p = {g: grip["slip_probability"] for g, grip in self.grips.items()}
        worst = max(p, key=lambda g: p[g])
        return (f"slipped (slip probability {100 * (1 - np.prod([1 - v for v in p.values()])):.0f}"
                f" %, largest {worst} at {self.grips[worst]['misalign_deg']:.0f} deg, "
                f"{self.grips[worst]['offcentre_um']:.1f} µm off-centre)")  # fmt: skip


def validate(
    dataset: Path,
    out: Path,
    *,
    motion: Motion = "safe",
    fuse_depth: bool = True,
    sim: SimSettings | None = None,
    grasp: GraspParams | None = None,
    regrip_attempts: int = 1,
) -> tuple[list[BondRow], dict[str, Any]]:
    """Run every bond with a truth on the simulated platform; write the summary; return both.

    ``grasp``: the runs' planning (None: the rig profile, `run_simulated`);
    ``regrip_attempts``: grasps more after a slip (0: the paper's protocol).
    """
    sim = SimSettings() if sim is None else sim
    grasp = rig_grasp_params(sim.contact.jaw_tolerance_deg()) if grasp is None else grasp
    ds_path = dataset / "dataset.json" if dataset.is_dir() else dataset
    ds = read_dataset(ds_path)
    calib = read_calib(ds.calib)
    rows = []
    for entry in ds.bonds:
        if entry.truth is None:
            logger.warning("%s: no truth.json, skipped", entry.id)
            continue
        run_dir = out / "runs" / entry.id
        if run_dir.exists():
            for old in sorted(run_dir.iterdir()):
                old.unlink()
        outcome, account = run_simulated(
            ds_path, entry.id, run_dir, motion=motion, fuse_depth=fuse_depth, sim=sim,
            grasp=grasp, regrip_attempts=regrip_attempts,
        )  # fmt: skip
        log = read_run_log(run_dir / "log.jsonl")
        truth = read_truth(entry.truth)
        each = [jaw_errors(log, calib, truth, closing=k) for k in range(len(closings(log)))]
        errors = each[-1] if each else None  # the last closing's, the one the outcome is of
        peak = None if outcome.pull is None else float(outcome.pull["peak_mN"])
        rows.append(
            BondRow(
                bond=entry.id,
                outcome=outcome.outcome,
                phases_s=outcome.phases_s,
                test_s=outcome.test_s,
                jaw_error_um=None if errors is None else errors.error_um,
                strength_mN=peak if outcome.outcome == "broken" else None,
                true_strength_mN=account["f_break_mN"],
                detail=outcome.detail,
                truth_graspable=truth.graspable,
                grips=account["grips"],
                calibration_error=log.start["config"].get("calibration_error"),
                attempts=outcome.attempts,
                first_grips=account["closings"][0]["grips"] if account["closings"] else None,
                closing_jaw_worst_um=tuple(e.worst_um for e in each if e is not None),
            )
        )
        logger.info("%s: %s", entry.id, outcome.outcome)
    summary = summarise(rows, motion) | {
        "regrip_attempts": regrip_attempts,
        "fuse_depth": fuse_depth,
        "planning": {
            "turn": grasp.turn,
            "jaw_tolerance_deg": grasp.jaw_tolerance_deg,
            "objective": grasp.objective,
            "align_resolution_deg": grasp.align_resolution_deg,
        },
    }
    write_json(out / "summary.json", summary)
    return rows, summary


def summarise(rows: list[BondRow], motion: str) -> dict[str, Any]:
    """The summary of a validation run (``summary.json``)."""
    judged = [r for r in rows if r.outcome not in ("ungraspable",)]
    broken = [r for r in judged if r.outcome == "broken"]
    broken_first = [r for r in judged if r.first_outcome == "broken"]
    regripped = [r for r in judged if r.regripped]
    times = [r.test_s for r in judged if r.test_s is not None]
    with_jaws = [r for r in judged if r.jaw_error_um is not None]
    within = [r for r in with_jaws if max(r.jaw_error_um.values()) <= JAW_TOLERANCE_UM]  # type: ignore[union-attr]
    strength = [e for e in (r.strength_error for r in broken) if e is not None]
    strength_regripped = [
        e for e in (r.strength_error for r in broken if r.regripped) if e is not None
    ]
    every_closing = [w for r in judged for w in r.closing_jaw_worst_um]
    phases = {
        p: statistics.median([r.phases_s[p] for r in judged if p in r.phases_s])
        for p in PHASES
        if any(p in r.phases_s for r in judged)
    }
    worst = [max(r.jaw_error_um.values()) for r in with_jaws]  # type: ignore[union-attr]
    worst_jaw = None
    if worst:
        worst_jaw = {"median": float(np.median(worst)), "p95": float(np.percentile(worst, 95)),
                     "max": float(max(worst))}  # fmt: skip
    failures = [
        {"bond": r.bond, "outcome": r.outcome, "cause": r.cause,
         "worst_jaw_error_um": None if r.jaw_error_um is None else max(r.jaw_error_um.values())}
        for r in judged
        if r.outcome != "broken"
    ]  # fmt: skip
    # The success the contact model allows at these grips: each run's chance that its first
    # closing slips nowhere (0 where a gripper held nothing), averaged over the judged-graspable
    # runs that closed: the first attempt's, comparable with the paper's protocol.
    chances = [
        float(np.prod([1.0 - g["slip_probability"] if g["held"] else 0.0 for g in grips]))
        for grips in (list(r.first_grips.values()) for r in judged if r.first_grips)
    ]
    # The yield: bonds graspable on their true fibres by the paper's conditions (truth.json),
    # and how many of them the run turned away (judged ungraspable).
    truly = [r for r in rows if r.truth_graspable]
    turned_away = [r for r in truly if r.outcome == "ungraspable"]
    errors = [r.calibration_error for r in rows if r.calibration_error]
    matrices = [v for e in errors for f in e["matrix_rms_px"].values() for v in f.values()]
    calibration = None
    if matrices:
        axis = [e["axis_point_error_um"] for e in errors if e["axis_point_error_um"] is not None]
        calibration = {
            "matrix_rms_px_median": float(np.median(matrices)),
            "matrix_rms_px_max": float(max(matrices)),
            "axis_point_error_um_max": float(max(axis)) if axis else None,
        }
    return {
        "format": SUMMARY_FORMAT,
        "motion": motion,
        "n_bonds": len(rows),
        "n_graspable": len(judged),
        "n_truly_graspable": len(truly),
        "n_truly_graspable_turned_away": len(turned_away),
        "n_broken": len(broken),
        "success_rate_graspable": len(broken) / len(judged) if judged else None,
        "n_broken_first_attempt": len(broken_first),
        "first_attempt_success_rate": len(broken_first) / len(judged) if judged else None,
        "n_regripped": len(regripped),
        "regripped": [
            {
                "bond": r.bond,
                "outcomes": [a["outcome"] for a in r.attempts],
                "preload_mN": r.preload_mN,
                "strength_rel_error": r.strength_error,
                "strength_flagged": r.strength_flagged,
            }
            for r in regripped
        ],
        "median_time_per_test_s": statistics.median(times) if times else None,
        "outcomes": dict(Counter(r.outcome for r in rows)),
        "median_phase_s": phases,
        "jaws_within_15um_rate": len(within) / len(with_jaws) if with_jaws else None,
        "jaws_within_15um_rate_every_closing": (
            sum(w <= JAW_TOLERANCE_UM for w in every_closing) / len(every_closing)
            if every_closing
            else None
        ),
        "worst_jaw_error_um": worst_jaw,
        "failures": failures,
        "no_slip_chance_mean": float(np.mean(chances)) if chances else None,
        "calibration_error": calibration,
        "strength_rel_error_max": max(strength) if strength else None,
        "strength_rel_error_median": statistics.median(strength) if strength else None,
        "strength_rel_error_max_regripped": max(strength_regripped) if strength_regripped else None,
        "strength_flagged": [r.bond for r in broken if r.strength_flagged],
        "paper": PAPER,
    }
