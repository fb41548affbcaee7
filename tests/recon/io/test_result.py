"""The fiberbond-detect/1 result file: round trip and one clear error per malformed file."""

import json

import numpy as np
import pytest

from recon.errors import FormatError
from recon.io.result import (
    TIMING_KEYS,
    DetectResult,
    read_result,
    write_result,
)

_GRASP = {"primary_fiber": "A", "primary": [[0, 0, 0], [1, 0, 0]], "secondary": [0, 1, 0],
          "beta_deg": [1, 2, 3], "summed_distance_um": 700.0,
          "after_turn": {"primary": [[0, 1, 0], [0, 0, 0]], "secondary": [-1, 0, 0],
                         "bond_point": [0, 0.5, 0]},
          "targets": {"N": [1, 2, 3], "W": [4, 5, 6]}}  # fmt: skip
_MOVE = {"xy_shift_um": [10.0, -20.0], "alpha_rad": 0.3}
_PLANNED = {"graspable": True, "reason": None, "grasp": _GRASP, "alpha_rad": 0.3}
_SHORT_AFTER = {**_GRASP, "after_turn": {**_GRASP["after_turn"], "primary": [[0, 0, 0]]}}
_SLACK = {"condition_2_um": 158.0, "condition_3_um": 0.4, "condition_4_um": 192.0,
          "condition_5_deg": 20.0}  # fmt: skip
_NO_AXIS = {k: v for k, v in _GRASP.items() if k not in ("after_turn", "targets")}


def _legal() -> DetectResult:
    a = np.c_[np.arange(4.0), np.zeros(4), np.full(4, 3.0)]
    b = np.c_[np.full(3, 1.0), np.arange(3.0) - 1, np.full(3, 9.0)]
    return DetectResult(
        frame="N", legal=True, graspable=False, reason="no-primary-points",
        fibers_um={"A": a, "B": b},
        bond_point_um=np.array([1.0, 0.0, 6.0]), grasp=None, alpha_rad=None,
        params={"T": 30, "D_px": 100, "W_um": 50.0, "matcher": "epipolar"},
        timing_s=dict.fromkeys(TIMING_KEYS, 0.25),
    )  # fmt: skip


def _doc(tmp_path, **changes):
    path = write_result(tmp_path / "r.json", _legal())
    doc = json.loads(path.read_text())
    for key, value in changes.items():
        if value is ...:
            del doc[key]
        else:
            doc[key] = value
    path.write_text(json.dumps(doc))
    return path


def test_round_trip_keeps_values_and_extra_keys(tmp_path):
    path = _doc(tmp_path, note="kept")
    got = read_result(path)
    assert got.legal and got.graspable is False and got.reason == "no-primary-points"
    assert got.frame == "N"
    assert got.fibers_um is not None
    np.testing.assert_array_equal(got.fibers_um["B"], _legal().fibers_um["B"])  # type: ignore[index]
    np.testing.assert_array_equal(got.bond_point_um, [1, 0, 6])
    assert got.params["matcher"] == "epipolar" and got.timing_s["grasp"] == 0.25
    assert got.extra == {"note": "kept"}
    again = read_result(write_result(tmp_path / "again.json", got))
    assert again.extra == {"note": "kept"}


def test_illegal_results_read_back(tmp_path):
    illegal = DetectResult("N", False, False, "branch-points", None, None, None, None, {},
                           dict.fromkeys(TIMING_KEYS, 0.0))  # fmt: skip
    got = read_result(write_result(tmp_path / "i.json", illegal))
    assert got.reason == "branch-points" and got.fibers_um is None
    assert "fibers" not in json.loads((tmp_path / "i.json").read_text())


@pytest.mark.parametrize(
    ("changes", "key"),
    [
        ({"format": "fiberbond-detect/2"}, "format"),
        ({"format": "fiberbond-calib/1"}, "format"),
        ({"frame": "X"}, "frame"),
        ({"legal": ...}, "legal"),
        ({"legal": "yes"}, "legal"),
        ({"reason": "tangled"}, "reason"),
        ({"legal": False}, "reason"),  # illegal without a reason code
        ({"graspable": True, "reason": None}, "grasp"),  # graspable without a grasp
        ({"graspable": True}, "reason"),  # graspable with a reason
        ({"reason": "pairing"}, "reason"),  # legal but ungraspable for an illegal reason
        ({"reason": None}, "reason"),  # ungraspable without a reason
        ({"legal": False, "reason": "pairing", "graspable": None}, "graspable"),
        ({"grasp": _GRASP}, "grasp"),  # a grasp on an ungraspable bond
        ({"graspable": True, "reason": None, "grasp": _GRASP}, "alpha_rad"),
        ({"bond_point": None}, "bond_point"),  # a legal bond without its bond point
        ({"bond_point": ["1", "2", "3"]}, "bond_point"),  # numbers as strings
        ({"image_size_like": [True]}, None),  # an extra key is kept, not checked
        ({"fibers": {"A": [[0, 0, 0], [1, 1, 1]], "B": [[0, 0], [1, 1]]}}, "fibers.B"),
        ({"fibers": {"A": [[0, 0, 0], [1, 1, 1]]}}, "fibers.B"),
        ({"fibers": None}, "fibers"),  # a legal bond without fibres
        ({"bond_point": [1, 2]}, "bond_point"),
        ({"timing_s": {"total": 1.0}}, "timing_s.preprocess"),
        ({"params": [1, 2]}, "params"),
        ({"grasp": {"primary_fiber": "C"}}, "grasp.primary_fiber"),
        ({"grasp": {"primary_fiber": "A", "primary": [[0, 0, 0]]}}, "grasp.primary"),
        ({"alpha_rad": "0.3"}, "alpha_rad"),
        (_PLANNED, "stage_move"),  # after_turn without the move that predicts it
        (
            {**_PLANNED, "stage_move": _MOVE, "grasp": {**_GRASP, "slack": {"condition_2_um": 1}}},
            "grasp.slack.condition_3_um",
        ),
        ({**_PLANNED, "stage_move": _MOVE, "grasp": {**_GRASP, "slack": [1]}}, "grasp.slack"),
        ({**_PLANNED, "grasp": _NO_AXIS, "stage_move": _MOVE}, "grasp.after_turn"),
        ({**_PLANNED, "stage_move": {**_MOVE, "alpha_rad": 0.2}}, "stage_move.alpha_rad"),
        ({**_PLANNED, "stage_move": {"alpha_rad": 0.3}}, "stage_move.xy_shift_um"),
        ({**_PLANNED, "stage_move": {**_MOVE, "xy_shift_um": [1, 2, 0]}}, "stage_move.xy_shift_um"),
        ({**_PLANNED, "stage_move": [0, 0]}, "stage_move"),
        ({"stage_move": _MOVE}, "stage_move"),  # a move without a plan
        ({**_PLANNED, "grasp": {**_NO_AXIS, "targets": {"N": [1, 2, 3]}}}, "grasp.targets"),
        ({**_PLANNED, "stage_move": _MOVE, "grasp": _SHORT_AFTER}, "grasp.after_turn.primary"),
    ],
)
def test_malformed_results_name_the_key(tmp_path, changes, key):
    path = _doc(tmp_path, **changes)
    if key is None:
        assert read_result(path).extra == {k: v for k, v in changes.items()}
        return
    with pytest.raises(FormatError) as info:
        read_result(path)
    assert info.value.key == key
    assert "r.json" in str(info.value)


def test_a_full_grasp_block_is_validated_and_kept(tmp_path):
    got = read_result(
        _doc(tmp_path, **{**_PLANNED, "grasp": {**_GRASP, "slack": _SLACK}}, stage_move=_MOVE)
    )
    assert got.grasp is not None and got.grasp["slack"] == _SLACK
    assert got.grasp is not None and got.alpha_rad == 0.3
    np.testing.assert_array_equal(got.grasp["targets"]["W"], [4, 5, 6])
    np.testing.assert_array_equal(got.grasp["after_turn"]["secondary"], [-1, 0, 0])
    assert got.stage_move is not None
    np.testing.assert_array_equal(got.stage_move["xy_shift_um"], [10, -20])
    again = read_result(write_result(tmp_path / "again.json", got))
    assert again.stage_move is not None and again.stage_move["alpha_rad"] == 0.3
    doc = json.loads((tmp_path / "again.json").read_text())
    assert list(doc["stage_move"]) == ["xy_shift_um", "alpha_rad"]


def test_a_plan_without_a_stage_axis_has_no_move_nor_targets(tmp_path):
    got = read_result(_doc(tmp_path, **{**_PLANNED, "grasp": _NO_AXIS}))
    assert got.stage_move is None and got.grasp is not None
    assert "after_turn" not in got.grasp and got.grasp["targets"] == {}
    write_result(tmp_path / "again.json", got)
    assert "stage_move" not in json.loads((tmp_path / "again.json").read_text())


def test_not_json_is_one_clear_error(tmp_path):
    path = tmp_path / "r.json"
    path.write_text("{ not json")
    with pytest.raises(FormatError, match="not valid JSON"):
        read_result(path)
