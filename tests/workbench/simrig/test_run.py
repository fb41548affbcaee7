"""Scripted runs on the simulated platform: a break, a dry run, an end stop, a silent
controller, and a run killed by a real signal, each read back from its log."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from datetime import datetime
from pathlib import Path

import numpy as np
import pytest

from grasp.params import GraspParams
from recon.io.calib import read_calib
from recon.io.dataset import read_dataset, write_dataset
from recon.io.runlog import read_run_log
from recon.io.truth import read_truth
from workbench.logcheck import jaw_errors
from workbench.run import rig_grasp_params
from workbench.simrig.contact import ContactParams
from workbench.simrig.platform import PlatformLayout
from workbench.simrig.session import SensorNoise, SimSettings, run_simulated
from workbench.synth.dataset import synth_dataset
from workbench.validate import JAW_TOLERANCE_UM, validate

BOND = "b0007"  # graspable, and its seeded run holds and breaks (checked below)
ROOT = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("simrig") / "D"
    # Full resolution: at half resolution a pixel of disparity is 35 µm of depth.
    synth_dataset(out, n=7, seed=4242, scale=1.0, cases=["legal"])
    assert read_truth(out / BOND / "truth.json").graspable
    return out


def test_a_full_run_breaks_the_bond_and_the_log_says_where_the_jaws_were(dataset, tmp_path):
    outcome, account = run_simulated(dataset, BOND, tmp_path / "run")
    assert account["truth_outcome"] == "broken"
    assert outcome.outcome == "broken"
    assert outcome.pull is not None
    assert outcome.pull["peak_mN"] == pytest.approx(account["f_break_mN"], rel=0.05)
    assert set(outcome.phases_s) == {"detect", "align", "redetect", "approach", "close", "pull"}
    assert outcome.test_s == pytest.approx(sum(outcome.phases_s.values()), rel=1e-6)
    log = read_run_log(tmp_path / "run" / "log.jsonl")
    assert log.complete and log.start["format"] == "fiberbond-runlog/1"
    grips = log.events("grip")
    assert [g["gripper"] for g in grips] == ["N", "S", "W"]
    assert all(len(g["sensor_um"]) == 3 and len(g["sample_shift_um"]) == 2 for g in grips)
    # The rig planning turns the stage by the least-squares turn, not by result.json's Eq. (9)
    # one: the logged pose says so, and the turn left the sections within the simulated
    # gripper's tolerance of their jaws in root mean square (less the planning margin's angle,
    # which the search takes off).
    detection = log.events("detection")[0]
    move = next(d for d in log.events("decision") if d["what"] == "stage_move")
    assert move["turn"] == "least-squares" and move["eq9_alpha_rad"] == detection["alpha_rad"]
    assert move["alpha_rad"] != detection["alpha_rad"]
    rms = float(np.sqrt(np.mean(np.square(move["jaw_misalign_deg"]))))
    assert rms <= ContactParams().jaw_tolerance_deg()
    # Aligned: the re-detection's points, each at the mean height of both detections.
    targets = next(d for d in log.events("decision") if d["what"] == "targets")
    assert targets["source"] == "detect_2" and targets["depth"]["fused"] == [True] * 3
    assert grips[0]["sample_turn_rad"] == pytest.approx(move["alpha_rad"], abs=1e-4)
    errors = jaw_errors(
        log, read_calib(dataset / "calib.json"), read_truth(dataset / BOND / "truth.json")
    )
    # The tolerance, from the log alone (the contact model would hold up to 39 µm).
    assert errors is not None and errors.worst_um <= JAW_TOLERANCE_UM
    held = {g: account["grips"][g]["held"] for g in "NSW"}
    assert held == {"N": errors.primary, "S": errors.primary, "W": errors.secondary}
    for name in ("detect_1_c1.png", "detect_2_c2.png", "detect_1.json", "detect_2.json"):
        assert (tmp_path / "run" / name).is_file()


def test_sensor_errors_move_the_jaws_and_not_the_readings(dataset, tmp_path):
    """Readings hundreds of µm off the mechanics: the log (readings) says the jaws were on the
    fibres, the mechanics missed them."""
    sim = SimSettings(sensor_noise=SensorNoise(bias_um=300.0))
    outcome, account = run_simulated(dataset, BOND, tmp_path / "bias", sim=sim)
    log = read_run_log(tmp_path / "bias" / "log.jsonl")
    errors = jaw_errors(
        log, read_calib(dataset / "calib.json"), read_truth(dataset / BOND / "truth.json")
    )
    assert errors is not None and errors.worst_um <= JAW_TOLERANCE_UM
    assert outcome.outcome in ("missed", "slipped") and account["truth_outcome"] != "broken"
    assert [account["grips"][g]["held"] for g in "NSW"].count(None) >= 1


def test_a_dry_run_sends_no_move(dataset, tmp_path):
    # The paper's planning: the stage move checked is result.json's, Eq. (9)'s turn.
    outcome, account = run_simulated(
        dataset, BOND, tmp_path / "dry", dry_run=True, grasp=GraspParams()
    )
    assert outcome.outcome == "planned", outcome.detail
    assert account["moves_sent"] == 0
    log = read_run_log(tmp_path / "dry" / "log.jsonl")
    plan = next(d for d in log.events("decision") if d["what"] == "dry_run")
    assert plan["stage_move"]["alpha_rad"] == log.events("detection")[0]["alpha_rad"]
    assert [m["gripper"] for m in plan["moves"]] == ["N", "N", "S", "S", "W", "W"]
    assert plan["problems"] == []
    traffic = [line for r in log.events("traffic") for line in r["lines"]]
    assert traffic and not any(" -> :M" in line for line in traffic)


def test_an_approach_that_would_collide_moves_no_gripper(dataset, tmp_path):
    """Jaws with 1.2 mm keep-out boxes cannot all reach a bond: found before the first move."""
    sim = SimSettings(layout=PlatformLayout(keep_out_half_um=(600.0, 600.0, 150.0)))
    outcome, _ = run_simulated(dataset, BOND, tmp_path / "clash", sim=sim)
    assert outcome.outcome == "error" and "ApproachError" in outcome.detail
    assert "keep-out" in outcome.detail
    log = read_run_log(tmp_path / "clash" / "log.jsonl")
    check = next(d for d in log.events("decision") if d["what"] == "approach_check")
    assert check["problems"] and len(check["moves"]) >= 6
    assert log.events("error")[0]["step"] == "approach"
    sent = [x for r in log.events("traffic") for x in r["lines"] if " -> :MPA" in x]
    assert not [x for x in sent if int(x.split(":MPA")[1].split(",")[0]) < 9]  # no axis of N, S, W
    assert log.complete


def test_an_end_stop_stops_all_axes_and_the_log_says_where(dataset, tmp_path):
    outcome, _ = run_simulated(
        dataset, BOND, tmp_path / "stop", sim=SimSettings(end_stop=(2, 200.0))
    )
    assert outcome.outcome == "error" and "EndStopError" in outcome.detail
    log = read_run_log(tmp_path / "stop" / "log.jsonl")
    error = log.events("error")[0]
    assert error["step"] == "approach" and "N.z" in error["message"]
    assert error["not_stopped"] == []
    stops = [x for r in log.events("traffic") for x in r["lines"] if x.split()[-1].startswith(":S")]
    assert len([x for x in stops if " -> :S" in x]) >= 15
    assert log.complete


def test_a_silent_controller_stops_everything_within_one_deadline(dataset, tmp_path):
    outcome, _ = run_simulated(dataset, BOND, tmp_path / "mute", sim=SimSettings(silent_after=40))
    assert outcome.outcome == "error" and "DeviceTimeout" in outcome.detail
    log = read_run_log(tmp_path / "mute" / "log.jsonl")
    error = log.events("error")[0]
    assert error["not_stopped"] == list(range(15))  # nothing answered ...
    lines = [x for r in log.events("traffic") for x in r["lines"]]
    burst = [i for i, x in enumerate(lines) if " -> :S" in x]
    # ... but all 15 stops went out back to back, then one deadline's wait for the replies.
    assert len(burst) >= 15 and burst[-1] - burst[-15] == 14
    assert "15 of 15 unanswered" in lines[burst[-1] + 1]

    def stamp(line: str) -> datetime:
        return datetime.fromisoformat(line.split()[0].replace("Z", "+00:00"))

    # Every stop on the wire within milliseconds of the first, the wait bounded by one deadline.
    deadline_s = log.start["config"]["rig_config"]["mcs"]["deadline_s"]
    first, last, done = (stamp(lines[i]) for i in (burst[-15], burst[-1], burst[-1] + 1))
    assert (last - first).total_seconds() < 0.05
    assert deadline_s - 0.05 <= (done - first).total_seconds() <= deadline_s + 1.0
    raise_decision = [d for d in log.events("decision") if d["what"] == "raise"]
    assert raise_decision and raise_decision[-1]["done"] is False


def test_a_killed_run_leaves_a_readable_log(dataset, tmp_path):
    out = tmp_path / "killed"
    proc = subprocess.Popen(
        [sys.executable, "-m", "workbench", "run", "--dataset", str(dataset), "--bond", BOND,
         "--out", str(out)],
        cwd=ROOT,
        env=os.environ | {"PYTHONPATH": str(ROOT)},
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        log_path = out / "log.jsonl"
        for _ in range(1200):  # until the first detection is logged (at most 2 min)
            if log_path.exists() and '"event": "detection"' in log_path.read_text():
                break
            time.sleep(0.1)
        else:
            pytest.fail("the run never logged its first detection")
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    log = read_run_log(out / "log.jsonl")
    assert not log.complete
    # Each record reached the file whole when it was written: the log ends on a record.
    assert not log.torn_tail
    assert log.events("detection")
    text = log.describe()
    assert "INCOMPLETE" in text and f"last record '{log.records[-1]['event']}'" in text
    assert np.isfinite(log.records[-1]["t_s"])


def test_validate_tables_each_bond_and_sums_up_against_the_paper(dataset, tmp_path):
    ds = read_dataset(dataset / "dataset.json")
    other = next(b for b in ds.bonds if b.truth and not read_truth(b.truth).graspable)
    pair = write_dataset(
        tmp_path / "pair.json", dataclasses.replace(ds, bonds=(ds.bond(BOND), other))
    )
    rows, summary = validate(pair, tmp_path / "v")
    assert [r.bond for r in rows] == [BOND, other.id]
    assert rows[0].outcome == "broken" and rows[0].cause == ""
    assert rows[1].outcome == "ungraspable" and rows[1].jaw_error_um is None
    assert json.loads((tmp_path / "v" / "summary.json").read_text()) == summary
    assert (summary["n_bonds"], summary["n_graspable"], summary["n_broken"]) == (2, 1, 1)
    assert summary["success_rate_graspable"] == 1.0 and summary["failures"] == []
    p_slip = [g["slip_probability"] for g in rows[0].grips.values()]
    assert summary["no_slip_chance_mean"] == pytest.approx(np.prod([1 - p for p in p_slip]))
    assert summary["median_time_per_test_s"] == pytest.approx(rows[0].test_s)
    assert summary["jaws_within_15um_rate"] == 1.0
    assert summary["worst_jaw_error_um"]["max"] == pytest.approx(max(rows[0].jaw_error_um.values()))
    assert summary["strength_rel_error_max"] < 0.05
    # The rig planning with the simulated gripper's tolerance, and its yield: the one bond
    # graspable on its true fibres was kept.
    assert summary["planning"] == {
        "turn": "least-squares",
        "jaw_tolerance_deg": ContactParams().jaw_tolerance_deg(),
        "objective": "alignment",
        "align_resolution_deg": 1.0,
    }
    assert (summary["n_truly_graspable"], summary["n_truly_graspable_turned_away"]) == (1, 0)
    assert 0.005 < summary["calibration_error"]["matrix_rms_px_median"] < 0.1
    for bond in (BOND, other.id):
        assert read_run_log(tmp_path / "v" / "runs" / bond / "log.jsonl").complete


def test_a_gripper_tolerating_no_angle_turns_every_truly_graspable_bond_away(dataset, tmp_path):
    ds = read_dataset(dataset / "dataset.json")
    one = write_dataset(tmp_path / "one.json", dataclasses.replace(ds, bonds=(ds.bond(BOND),)))
    rows, summary = validate(one, tmp_path / "v", grasp=rig_grasp_params(0.0))
    assert rows[0].outcome == "ungraspable" and rows[0].detail == "no-straight-combination"
    assert (summary["n_truly_graspable"], summary["n_truly_graspable_turned_away"]) == (1, 1)
    assert summary["n_graspable"] == 0 and summary["success_rate_graspable"] is None


def test_a_slipped_first_grip_is_regripped_and_broken_and_the_log_shows_both(dataset, tmp_path):
    """The first closing slips (a forced fault); the run tells it from the curve, lets go,
    rises, withdraws, re-detects, re-plans and breaks the bond at the second closing."""
    sim = SimSettings(forced_slips=1)
    outcome, account = run_simulated(dataset, BOND, tmp_path / "re", sim=sim)
    assert outcome.outcome == "broken" and outcome.first_outcome == "slipped"
    assert [a["outcome"] for a in outcome.attempts] == ["slipped", "broken"]
    assert [c["truth_outcome"] for c in account["closings"]] == ["slipped", "broken"]
    # The slipped pull rose to the grip's friction limit, below the breaking force; the
    # re-gripped bond is the same bond (no damage by default): measured within 5 % of it.
    f_slip = account["closings"][0]["f_slip_mN"]
    assert outcome.attempts[0]["peak_mN"] == pytest.approx(f_slip, rel=0.05)
    assert f_slip < account["f_break_mN"] == account["f_break_last_mN"]
    assert outcome.pull is not None
    assert outcome.pull["peak_mN"] == pytest.approx(account["f_break_mN"], rel=0.05)
    # The time per test counts the re-grip.
    assert set(outcome.phases_s) == {"detect", "align", "redetect", "approach", "close", "pull",
                                     "regrip"}  # fmt: skip
    assert outcome.test_s == pytest.approx(sum(outcome.phases_s.values()), rel=1e-6)
    log = read_run_log(tmp_path / "re" / "log.jsonl")
    assert log.complete and log.records[-1]["attempts"] == list(outcome.attempts)
    events = [r["event"] for r in log.records]
    # Both closings: three grip records each, then the pull; the re-grip between them.
    first_pull, attempt = events.index("pull_analysis"), events.index("attempt")
    assert events.count("grip") == 6 and events.count("pull_analysis") == 2
    assert events[:first_pull].count("grip") == 3 and first_pull < attempt
    record = log.records[attempt]
    assert (record["attempt"], record["of"]) == (2, 2) and "slipped" in record["why"]
    assert record["previous_peak_mN"] == outcome.attempts[0]["peak_mN"]
    analyses = log.events("pull_analysis")
    assert not analyses[0]["broken"] and analyses[1]["broken"]
    # New images after withdrawing: a third detection, and the second closing's targets from it.
    assert [d["name"] for d in log.events("detection")] == ["detect_1", "detect_2", "detect_3"]
    assert (tmp_path / "re" / "detect_3_c1.png").is_file()
    sources = [d["source"] for d in log.events("decision") if d["what"] == "targets"]
    assert sources[0] == "detect_2" and sources[1] in ("detect_3", "attempt 1")
    moved = [r["gripper"] for r in log.records[attempt:] if r["event"] == "moved"]
    assert moved == ["W", "S", "N", "N", "S", "W"]  # withdrawn in reverse, then the approach
    # From the log alone, each closing's jaws on their fibres.
    calib, truth = read_calib(dataset / "calib.json"), read_truth(dataset / BOND / "truth.json")
    errors = [jaw_errors(log, calib, truth, closing=k) for k in (0, 1)]
    assert all(e is not None and e.worst_um <= JAW_TOLERANCE_UM for e in errors)
    assert errors[1] == jaw_errors(log, calib, truth)
    # The stage did not move between the closings.
    grips = log.events("grip")
    assert grips[0]["sample_turn_rad"] == grips[3]["sample_turn_rad"]


def test_no_regrip_is_the_papers_protocol_one_closing(dataset, tmp_path):
    sim = SimSettings(forced_slips=1)
    outcome, once = run_simulated(dataset, BOND, tmp_path / "p", sim=sim, regrip_attempts=0)
    assert outcome.outcome == "slipped" and len(outcome.attempts) == 1
    assert len(once["closings"]) == 1
    log = read_run_log(tmp_path / "p" / "log.jsonl")
    events = [r["event"] for r in log.records]
    assert "attempt" not in events and events.count("grip") == 3
    assert [d["name"] for d in log.events("detection")] == ["detect_1", "detect_2"]
    assert "regrip" not in outcome.phases_s
    # Two slips with one re-grip allowed: two closings, and the run ends slipped.
    twice, account = run_simulated(dataset, BOND, tmp_path / "t", sim=SimSettings(forced_slips=2))
    assert [a["outcome"] for a in twice.attempts] == ["slipped", "slipped"]
    assert twice.outcome == "slipped" and len(account["closings"]) == 2
    # Up to the first pull's end the re-grip changes nothing: the same grips, the same drawn
    # mechanics, the same peak (the clock differs by the CPU seconds of detection, which the
    # channel's drift follows).
    assert account["closings"][0] == once["closings"][0]
    assert account["f_break_mN"] == once["f_break_mN"]
    assert twice.attempts[0]["peak_mN"] == pytest.approx(outcome.attempts[0]["peak_mN"], rel=0.01)


def test_validate_flags_a_regripped_bond_a_slip_has_weakened(dataset, tmp_path):
    """With damage from the slipped pull (``slip_damage``) the re-gripped bond breaks weaker
    than it was: its measured strength is off by more than 5 % and flagged, not hidden."""
    from workbench.simrig.force import MechanicsParams

    ds = read_dataset(dataset / "dataset.json")
    one = write_dataset(tmp_path / "one.json", dataclasses.replace(ds, bonds=(ds.bond(BOND),)))
    sim = SimSettings(forced_slips=1, mechanics=MechanicsParams(slip_damage=0.5))
    rows, summary = validate(one, tmp_path / "v", sim=sim)
    row = rows[0]
    assert row.outcome == "broken" and row.first_outcome == "slipped" and row.regripped
    assert row.preload_mN == pytest.approx(row.attempts[0]["peak_mN"])
    assert row.strength_error is not None and row.strength_error > 0.05 and row.strength_flagged
    assert summary["success_rate_graspable"] == 1.0
    assert summary["first_attempt_success_rate"] == 0.0 and summary["n_broken_first_attempt"] == 0
    assert summary["n_regripped"] == 1 and summary["regrip_attempts"] == 1
    assert summary["strength_flagged"] == [BOND]
    assert summary["regripped"][0]["outcomes"] == ["slipped", "broken"]
    assert summary["jaws_within_15um_rate_every_closing"] == 1.0
    assert len(row.closing_jaw_worst_um) == 2
    # The no-slip chance is the first closing's (the paper's protocol), from its grips.
    assert row.first_grips is not None
    p_slip = [g["slip_probability"] for g in row.first_grips.values()]
    assert summary["no_slip_chance_mean"] == pytest.approx(np.prod([1 - p for p in p_slip]))
