"""JSON helpers: atomic writes, version checks, shape checks."""

import os
from pathlib import Path

import numpy as np
import pytest

from recon.errors import FormatError
from recon.io.jsonfile import Doc, check_format, load_json, write_json


def test_write_json_converts_numpy_and_replaces_atomically(tmp_path):
    path = write_json(tmp_path / "a" / "out.json", {"x": np.arange(3), "y": np.float64(2.5)})
    assert load_json(path) == {"x": [0, 1, 2], "y": 2.5}
    with pytest.raises(ValueError):
        write_json(path, {"x": float("nan")})
    # The failed write left the old file whole and no temporary file behind.
    assert load_json(path) == {"x": [0, 1, 2], "y": 2.5}
    assert sorted(p.name for p in path.parent.iterdir()) == ["out.json"]


def test_check_format_accepts_minor_versions_only_of_the_known_major():
    path = Path("x.json")
    assert check_format({"format": "fiberbond-truth/1.3"}, "fiberbond-truth", 1, path) == 3
    assert check_format({"format": "fiberbond-truth/1"}, "fiberbond-truth", 1, path) == 0
    with pytest.raises(FormatError, match="unknown major version '2.0'"):
        check_format({"format": "fiberbond-truth/2.0"}, "fiberbond-truth", 1, path)
    with pytest.raises(FormatError, match="key 'format': missing"):
        check_format({}, "fiberbond-truth", 1, path)


def test_arrays_are_checked_for_shape_finiteness_and_booleans():
    doc = Doc({"pts": [[1, 2, 3]], "sq": [[1, 2], [3, 4]], "ragged": [[1, 2, 3], [4, 5]],
               "inf": [[1, 2, float("inf")]], "flag": [[1, True, 3]], "big": [1e300, 0]},
              Path("x.json"))  # fmt: skip
    assert doc.array("pts", (None, 3)).shape == (1, 3)
    with pytest.raises(FormatError, match=r"key 'sq': expected a Nx3 array of numbers, got 2x2"):
        doc.array("sq", (None, 3))
    with pytest.raises(FormatError, match="expected a Nx3 array"):
        doc.array("ragged", (None, 3))
    with pytest.raises(FormatError, match="non-finite"):
        doc.array("inf", (None, 3))
    with pytest.raises(FormatError, match="got a boolean"):
        doc.array("flag", (None, 3))
    with pytest.raises(FormatError, match="key 'big': expected magnitudes of at most 1000"):
        doc.array("big", (2,), max_abs=1e3)
    with pytest.raises(FormatError, match="key 'pts': expected at least 2 entries"):
        doc.array("pts", (None, 3), min_len=2)


def test_the_cursor_names_the_full_key_path():
    raw = {"bonds": [{"id": "a", "n": 2}, {"id": 3, "n": True, "images": {"C1": "gone.png"}}]}
    bonds = Doc(raw, Path("/data/dataset.json")).docs("bonds")
    assert bonds[0].str("id") == "a" and bonds[0].integer("n", min=1) == 2
    with pytest.raises(FormatError, match=r"^dataset.json: key 'bonds\[1\].id': expected a string"):
        bonds[1].str("id")
    with pytest.raises(
        FormatError, match=r"key 'bonds\[1\].n': expected a finite number, got True"
    ):
        bonds[1].integer("n")
    with pytest.raises(FormatError, match=r"key 'bonds\[0\].images': missing"):
        bonds[0].sub("images")
    with pytest.raises(FormatError, match=r"key 'bonds\[1\].images.C1': names a file that does"):
        bonds[1].sub("images").file("C1")
    with pytest.raises(FormatError, match=r"key 'bonds\[0\].id': expected one of \('b',\)"):
        bonds[0].str("id", choices=("b",))
    with pytest.raises(FormatError, match=r"key 'bonds\[0\].n': expected a number > 2"):
        bonds[0].number("n", above=2)
    with pytest.raises(FormatError, match=r"key 'bonds\[0\].n': expected a number >= 3 and <= 4"):
        bonds[0].number("n", min=3, max=4)
    with pytest.raises(FormatError, match=r"key 'bonds\[0\].n': unknown field; expected one of"):
        bonds[0].names(("id",), what="field")
    with pytest.raises(FormatError, match=r"key 'bonds\[1\].id': expected an object, got 3"):
        bonds[1].sub("id")


def test_top_level_must_be_an_object(tmp_path):
    path = tmp_path / "list.json"
    path.write_text("[1, 2]")
    with pytest.raises(FormatError, match="list.json: expected a JSON object"):
        load_json(path)


def test_written_files_follow_the_umask_not_mkstemp(tmp_path):
    path = write_json(tmp_path / "shared.json", {"a": 1})
    mask = os.umask(0o022)
    os.umask(mask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~mask
