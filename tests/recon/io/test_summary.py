"""summary.json and calibration_check.json: round trip and one clear error per fault."""

import json
from pathlib import Path

import pytest

from recon.calibration.compare import CalibrationComparison, FrameComparison
from recon.errors import FormatError
from recon.io.calibration_check import (
    CalibrationCheck,
    read_calibration_check,
    write_calibration_check,
)
from recon.io.summary import DetectSummary, read_summary, write_summary

SUMMARY = DetectSummary(
    dataset="ds/dataset.json", calib="ds/calib.json", legal=3, graspable=1, illegal=2,
    reasons={"end-points": 2, "no-primary-points": 2}, errors={"b0007": "c2.png: truncated"},
    params={"T": 30, "matcher": "epipolar"}, seconds=1.5, extra={"kept": True},
)  # fmt: skip
CHECK = CalibrationCheck(
    solved=Path("run/calib.json"),
    reference=Path("ds/calib.json"),
    comparison=CalibrationComparison(
        frames=(
            FrameComparison("N", {"C1": 0.02, "C2": 0.03}, 0.4, 1.1),
            FrameComparison("W", {"C1": 0.05, "C2": 0.01}, 0.6, 1.9),
        ),
        t_c_error_px=0.2,
        axis_point_error_um=3.5,
        axis_angle_error_deg=0.01,
    ),
)


def test_summary_round_trip(tmp_path):
    path = write_summary(tmp_path / "summary.json", SUMMARY)
    assert json.loads(path.read_text())["format"] == "fiberbond-detect-summary/1"
    assert read_summary(path) == SUMMARY


def test_calibration_check_round_trip_with_and_without_a_stage_axis(tmp_path):
    path = write_calibration_check(tmp_path / "calibration_check.json", CHECK)
    assert read_calibration_check(path) == CHECK
    no_axis = CalibrationComparison(CHECK.comparison.frames, 0.2, None, None)
    check = CalibrationCheck(CHECK.solved, CHECK.reference, no_axis)
    assert read_calibration_check(write_calibration_check(path, check)) == check


@pytest.mark.parametrize(
    ("key", "value", "words"),
    [
        ("legal", True, "finite number"),
        ("graspable", -1, ">= 0"),
        ("illegal", 1.5, "whole number"),
        ("errors", ["b0007"], "expected an object"),
        ("reasons", {"end-points": "2"}, "finite number"),
        ("seconds", None, "finite number"),
    ],
)
def test_a_bad_summary_names_the_key(tmp_path, key, value, words):
    path = write_summary(tmp_path / "summary.json", SUMMARY)
    doc = json.loads(path.read_text())
    doc[key] = value
    path.write_text(json.dumps(doc))
    with pytest.raises(FormatError, match=words) as info:
        read_summary(path)
    where = key if key != "reasons" else "reasons.end-points"
    assert info.value.key == where and info.value.path == path


@pytest.mark.parametrize(
    ("edit", "key", "words"),
    [
        (lambda d: d.pop("format"), "format", "missing"),
        (lambda d: d["frames"][1].update(frame="Q"), "frames[1].frame", "expected one of"),
        (lambda d: d["frames"][0]["reprojection_rms_px"].update(C3=0.1),
         "frames[0].reprojection_rms_px.C3", "unknown key"),
        (lambda d: d.update(t_c_error_px=-1.0), "t_c_error_px", ">= 0"),
        (lambda d: d.update(frames={}), "frames", "expected an array"),
    ],
)  # fmt: skip
def test_a_bad_calibration_check_names_the_key(tmp_path, edit, key, words):
    path = write_calibration_check(tmp_path / "calibration_check.json", CHECK)
    doc = json.loads(path.read_text())
    edit(doc)
    path.write_text(json.dumps(doc))
    with pytest.raises(FormatError, match=words) as info:
        read_calibration_check(path)
    assert info.value.key == key
