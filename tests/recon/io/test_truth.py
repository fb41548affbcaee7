"""truth.json: round trip, extra keys kept, and one FormatError naming file and key per fault."""

import json

import numpy as np
import pytest

from recon.errors import FormatError
from recon.io.truth import FiberTruth, Truth, read_truth, write_truth


def _line(start, direction, length_um, step_um=4.0):
    s = np.arange(0.0, length_um + 1e-9, step_um)
    return np.asarray(start, float) + s[:, None] * np.asarray(direction, float)


@pytest.fixture()
def truth():
    return Truth(
        frame="N",
        fibers={
            "A": FiberTruth(_line([-500, 0, 3], [1, 0, 0], 1000), 30.0),
            "B": FiberTruth(_line([0, -400, 9], [0, 1, 0], 800), 24.0),
        },
        top="B",
        bond_point_um=np.array([0.0, 0.0, 6.0]),
        legal=True,
        graspable=None,
        case="legal",
        extra={"note": "hand-made"},
    )


def _doc(tmp_path, truth):
    return json.loads(write_truth(tmp_path / "truth.json", truth).read_text())


def test_round_trip(tmp_path, truth):
    path = write_truth(tmp_path / "truth.json", truth)
    back = read_truth(path)
    assert back.frame == "N" and back.top == "B" and back.legal is True
    assert back.graspable is None and back.case == "legal"
    assert back.extra == {"note": "hand-made"}
    for name in ("A", "B"):
        np.testing.assert_array_equal(
            back.fibers[name].centerline_um, truth.fibers[name].centerline_um
        )
        assert back.fibers[name].width_um == truth.fibers[name].width_um
    np.testing.assert_array_equal(back.bond_point_um, truth.bond_point_um)
    assert json.loads(path.read_text())["format"] == "fiberbond-truth/1"


def test_third_fibre_kept(tmp_path, truth):
    doc = _doc(tmp_path, truth)
    doc["fibers"]["C"] = {
        "centerline": _line([0, 0, 0], [0.6, 0.8, 0], 50).tolist(),
        "width_um": 20,
    }
    path = tmp_path / "t.json"
    path.write_text(json.dumps(doc))
    assert set(read_truth(path).fibers) == {"A", "B", "C"}


def _set(doc, dotted, value):
    *parents, last = dotted.split(".")
    for key in parents:
        doc = doc[key]
    if value is _DELETE:
        del doc[last]
    else:
        doc[last] = value


_DELETE = object()


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("format", "fiberbond-truth/2", "unknown major version"),
        ("format", "fiberbond-calib/1", "expected a 'fiberbond-truth' file"),
        ("frame", "Q", "expected one of"),
        ("fibers.B", _DELETE, "missing"),
        ("fibers.A.centerline", [[0, 0], [1, 1]], "expected a Nx3 array"),
        ("fibers.A.centerline", [[0, 0, 0]], "expected at least 2"),
        ("fibers.A.centerline", [[0, 0, 0], [5.5, 0, 0]], "at most 5.0 µm apart"),
        ("fibers.A.width_um", -3, "expected a number > 0"),
        ("fibers.A.width_um", "wide", "finite number"),
        ("top", "Z", "names no fibre"),
        ("bond_point", [1, 2], "expected a 3 array"),
        ("legal", "yes", "true or false"),
        ("graspable", 1, "true, false or null"),
        ("legal", _DELETE, "missing"),
    ],
)
def test_bad_files_name_the_key(tmp_path, truth, key, value, message):
    doc = _doc(tmp_path, truth)
    _set(doc, key, value)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(FormatError, match=message) as info:
        read_truth(path)
    assert info.value.key == key
    assert info.value.path == path
    assert "bad.json" in str(info.value)


def test_bad_json(tmp_path):
    path = tmp_path / "truth.json"
    path.write_text('{"format": "fiberbond-truth/1",')
    with pytest.raises(FormatError, match="not valid JSON") as info:
        read_truth(path)
    assert info.value.path == path
