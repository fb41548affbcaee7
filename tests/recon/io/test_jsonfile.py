"""JSON helpers: atomic writes, version checks, shape checks."""

import os
from pathlib import Path

import numpy as np
import pytest

from recon.errors import FormatError
from recon.io.jsonfile import as_array, check_format, load_json, write_json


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


def test_as_array_checks_shape_and_finiteness():
    path = Path("x.json")
    assert as_array([[1, 2, 3]], (None, 3), path, "pts").shape == (1, 3)
    with pytest.raises(FormatError, match=r"key 'pts': expected a Nx3 array of numbers, got 2x2"):
        as_array([[1, 2], [3, 4]], (None, 3), path, "pts")
    with pytest.raises(FormatError, match="expected a Nx3 array"):
        as_array([[1, 2, 3], [4, 5]], (None, 3), path, "pts")
    with pytest.raises(FormatError, match="non-finite"):
        as_array([[1, 2, float("inf")]], (None, 3), path, "pts")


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
