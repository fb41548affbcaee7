"""sequence.json: round trip, and one clear FormatError per kind of bad input."""

import json

import cv2
import numpy as np
import pytest

from recon.calibration.grid import GRIPPER_LAYOUTS, TARGET_LAYOUT
from recon.errors import FormatError
from recon.io.sequence import (
    CalibrationSequence,
    GridPosition,
    ManipulatorSequence,
    StageTurn,
    TargetSequence,
    read_sequence,
    write_sequence,
)


@pytest.fixture
def folder(tmp_path):
    """A two-position, one-frame sequence with real (blank) images, written to tmp_path."""
    (tmp_path / "N").mkdir()
    (tmp_path / "target").mkdir()
    names = [
        "N/c1_00.png",
        "N/c2_00.png",
        "N/c1_01.png",
        "N/c2_01.png",
        "target/c1.png",
        "target/c2.png",
    ]
    for name in names:
        cv2.imwrite(str(tmp_path / name), np.zeros((6, 8), np.uint8))
    positions = tuple(
        GridPosition(
            np.array([1.0, 2.0, 3.0]) * (k + 1),
            {"C1": tmp_path / f"N/c1_0{k}.png", "C2": tmp_path / f"N/c2_0{k}.png"},
        )
        for k in range(2)
    )
    pair = {"C1": tmp_path / "target/c1.png", "C2": tmp_path / "target/c2.png"}
    sequence = CalibrationSequence(
        image_size=(8, 6),
        manipulators={"N": ManipulatorSequence("N", GRIPPER_LAYOUTS["N"], positions)},
        target=TargetSequence(TARGET_LAYOUT, "N", pair, (StageTurn(0.5, pair),)),
        tool_offsets_um={"N": np.array([1.0, -2.0, -900.0])},
        zoom=2.5,
        extra={"note": {"kept": True}},
    )
    write_sequence(tmp_path / "sequence.json", sequence)
    return tmp_path


def test_round_trip(folder):
    doc = json.loads((folder / "sequence.json").read_text())
    assert doc["format"] == "fiberbond-sequence/1"
    assert doc["manipulators"]["N"]["positions"][1]["images"]["C2"] == "N/c2_01.png"
    seq = read_sequence(folder)
    assert seq.image_size == (8, 6)
    assert seq.manipulators["N"].layout == GRIPPER_LAYOUTS["N"]
    np.testing.assert_array_equal(seq.manipulators["N"].positions[1].reading_um, [2, 4, 6])
    assert seq.manipulators["N"].positions[0].images["C1"] == folder / "N/c1_00.png"
    assert seq.target.turns[0].angle_rad == 0.5
    assert seq.target.layout == TARGET_LAYOUT
    np.testing.assert_array_equal(seq.tool_offsets_um["N"], [1, -2, -900])
    assert seq.zoom == 2.5
    assert seq.extra == {"note": {"kept": True}}


def _edit(folder, change):
    path = folder / "sequence.json"
    doc = json.loads(path.read_text())
    change(doc)
    path.write_text(json.dumps(doc))
    return path


@pytest.mark.parametrize(
    ("change", "key", "message"),
    [
        (lambda d: d.pop("image_size"), "image_size", "missing"),
        (lambda d: d["manipulators"]["N"].pop("grid"), "manipulators.N.grid", "missing"),
        (lambda d: d.update(format="fiberbond-sequence/2"), "format", "unknown major version"),
        (
            lambda d: d["manipulators"]["N"]["positions"][1].update(reading_um=[1, 2]),
            "manipulators.N.positions[1].reading_um",
            "expected a 3 array",
        ),
        (
            lambda d: d["manipulators"]["N"]["positions"][0]["images"].update(C2="N/nope.png"),
            "manipulators.N.positions[0].images.C2",
            "does not exist",
        ),
        (
            lambda d: d["target"]["pair"].update(C1="target/gone.png"),
            "target.pair.C1",
            "does not exist",
        ),
        (
            lambda d: d["manipulators"]["N"]["grid"].update(n_x=2.5),
            "manipulators.N.grid.n_x",
            "whole number",
        ),
        (lambda d: d["manipulators"].update(Q={}), "manipulators.Q", "unknown frame"),
        (lambda d: d.pop("target"), "target", "missing"),
    ],
)
def test_bad_input_names_file_and_key(folder, change, key, message):
    path = _edit(folder, change)
    with pytest.raises(FormatError, match=message) as info:
        read_sequence(path)
    assert info.value.key == key
    assert "sequence.json" in str(info.value) and key in str(info.value)


def test_not_json(folder):
    (folder / "sequence.json").write_text("{format: oops")
    with pytest.raises(FormatError, match="not valid JSON") as info:
        read_sequence(folder)
    assert info.value.path == folder / "sequence.json"


def test_flat_field_frames_round_trip_and_must_exist(folder):
    (folder / "ff").mkdir()
    for name in ("c1_dark", "c1_flat"):
        cv2.imwrite(str(folder / "ff" / f"{name}.png"), np.zeros((6, 8), np.uint8))
    path = _edit(
        folder,
        lambda d: d.update(flat_field={"C1": {"dark": "ff/c1_dark.png", "flat": "ff/c1_flat.png"}}),
    )
    seq = read_sequence(path)
    assert seq.flat_field is not None and set(seq.flat_field) == {"C1"}
    assert seq.flat_field["C1"].flat == folder / "ff" / "c1_flat.png"
    assert "flat_field" not in seq.extra
    write_sequence(folder / "again.json", seq)
    assert json.loads((folder / "again.json").read_text())["flat_field"]["C1"]["dark"] == (
        "ff/c1_dark.png"
    )
    path = _edit(folder, lambda d: d["flat_field"]["C1"].update(flat="ff/none.png"))
    with pytest.raises(FormatError, match="does not exist") as info:
        read_sequence(path)
    assert info.value.key == "flat_field.C1.flat"
    path = _edit(folder, lambda d: d["flat_field"].update(C3=d["flat_field"]["C1"]))
    with pytest.raises(FormatError) as info:
        read_sequence(path)
    assert info.value.key == "flat_field.C3"
