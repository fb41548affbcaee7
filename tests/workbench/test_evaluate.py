"""Scoring results against truth, on hand-made results of known error."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from grasp.params import GraspParams
from grasp.plan import plan_grasp
from recon.detect import Detection
from recon.io.calib import read_calib
from recon.io.config import config_to_dict
from recon.io.dataset import read_dataset
from recon.io.result import TIMING_KEYS, DetectResult, write_result
from recon.io.truth import read_truth
from recon.types import Fibers3D
from workbench.evaluate import evaluate_results, targets_on_truth_um
from workbench.result import result_from_detection

SAMPLE = Path(__file__).resolve().parents[2] / "datasets" / "sample"


def _result(truth, *, shift_um, swap):
    a, b = truth.fibers["A"].centerline_um, truth.fibers["B"].centerline_um
    if swap:
        a, b = b, a
    return DetectResult(
        frame=truth.frame,
        legal=True,
        graspable=False,
        reason="no-primary-points",
        fibers_um={"A": a + shift_um, "B": b + shift_um},
        bond_point_um=truth.bond_point_um + shift_um,
        grasp=None,
        alpha_rad=None,
        params={},
        timing_s=dict.fromkeys(TIMING_KEYS, 0.5),
    )


def test_evaluation_of_known_errors_on_the_sample(tmp_path):
    dataset = read_dataset(SAMPLE / "dataset.json")
    legal = [e for e in dataset.bonds if read_truth(e.truth).legal]
    first, second = legal[0], legal[1]
    # Perfect fibres for one bond, named the other way round; 6 µm off (in z) for another.
    write_result(tmp_path / f"{first.id}.json", _result(read_truth(first.truth), shift_um=0.0,
                                                        swap=True))  # fmt: skip
    shift = np.array([0.0, 0.0, 6.0])
    write_result(tmp_path / f"{second.id}.json", _result(read_truth(second.truth), shift_um=shift,
                                                         swap=False))  # fmt: skip
    report = evaluate_results(SAMPLE / "dataset.json", tmp_path)
    rows = {r["id"]: r for r in report["bonds"]}
    assert rows[first.id]["fiber_dist_um"] == pytest.approx(0.0, abs=0.2)
    assert rows[second.id]["fiber_dist_um"] == pytest.approx(6.0, abs=0.2)
    assert rows[second.id]["bond_point_err_um"] == pytest.approx(6.0)
    summary = report["summary"]
    # Every other bond has no result: counted illegal, so the illegal ones agree.
    assert summary["missing_results"] == len(dataset.bonds) - 2
    n_legal = len(legal)
    assert summary["false_illegal"] == n_legal - 2
    assert summary["legal_agreement"] == pytest.approx(1 - (n_legal - 2) / len(dataset.bonds))
    assert summary["coverage"] == pytest.approx(2 / n_legal)
    graded = [read_truth(e.truth).graspable for e in legal]
    agree = sum(g is False for g in graded)  # every hand-made or missing result is ungraspable
    assert summary["graspable_agreement"] == pytest.approx(agree / n_legal)
    assert summary["grasp_validity"] is None  # no plan called graspable
    assert summary["graspable_recall"] == 0.0
    turned = [read_truth(e.truth).graspable for e in (first, second)]
    assert summary["graspable_turned_away"] == sum(bool(g) for g in turned)


def test_targets_are_scored_on_the_true_fibres_after_the_stage_move(tmp_path):
    dataset = read_dataset(SAMPLE / "dataset.json")
    calib = read_calib(dataset.calib)
    entry = next(e for e in dataset.bonds if read_truth(e.truth).graspable)
    truth = read_truth(entry.truth)
    fibers = Fibers3D(truth.frame, truth.fibers["A"].centerline_um,
                      truth.fibers["B"].centerline_um, truth.bond_point_um)  # fmt: skip
    plan = plan_grasp(fibers, GraspParams(), calib)
    result = result_from_detection(
        Detection(True, None, truth.frame, fibers, (), None, None, {}),
        config_to_dict(GraspParams()),
        plan,
    )
    assert result.stage_move is not None
    write_result(tmp_path / f"{entry.id}.json", result)
    report = evaluate_results(SAMPLE / "dataset.json", tmp_path)
    row = next(r for r in report["bonds"] if r["id"] == entry.id)
    truly = sum(bool(read_truth(e.truth).graspable) for e in dataset.bonds)
    assert report["summary"]["graspable_recall"] == pytest.approx(1 / truly)
    assert report["summary"]["graspable_turned_away"] == 0  # the others have no result
    assert row["grasp_valid"] and row["target_on_fiber_um"] < 0.1
    # A turn the plan did not predict leaves the jaws off the fibres.
    wrong = replace(result, stage_move={**result.stage_move, "alpha_rad": plan.alpha_rad + 0.2})
    assert targets_on_truth_um(wrong, truth, calib) > 50.0
