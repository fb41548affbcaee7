"""Hostile inputs through the command line: one error line, exit 1, nothing written."""

import json
import os
from pathlib import Path

import pytest

from tests.recon.io._png import huge_png
from workbench.cli import main

SAMPLE = Path(__file__).resolve().parents[3] / "datasets" / "sample"


def _dataset(folder, ids):
    """A dataset.json listing the sample's first bond once per id (files linked, not copied)."""
    folder.mkdir(parents=True)
    os.symlink(SAMPLE / "calib.json", folder / "calib.json")
    os.symlink(SAMPLE / "b0001", folder / "b0001")
    bonds = [{"id": i, "images": {"C1": "b0001/c1.png", "C2": "b0001/c2.png"}} for i in ids]
    doc = {"format": "fiberbond-dataset/1", "name": "hostile", "calib": "calib.json",
           "bonds": bonds}  # fmt: skip
    (folder / "dataset.json").write_text(json.dumps(doc))
    return folder


def _error_line(capsys):
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines  # one line, no traceback
    assert lines[0].startswith("fiberbond detect: error: dataset.json: key 'bonds[1].id': ")
    return lines[0]


@pytest.mark.parametrize(
    ("bad_id", "words"),
    [
        ("../../victim.json", "does not match"),
        ("/abs/victim", "does not match"),
        ("summary", "not summary"),
    ],
)
def test_an_id_that_would_escape_out_or_alias_the_summary_is_refused(tmp_path, capsys, bad_id,
                                                                     words):  # fmt: skip
    victim = tmp_path / "a" / "victim.json"  # where OUT/../../victim.json lands
    victim.parent.mkdir()
    victim.write_text("precious")
    data = _dataset(tmp_path / "a" / "b", ["b0001", bad_id])
    out = tmp_path / "a" / "b" / "out"
    assert main(["detect", "--dataset", str(data), "--out", str(out)]) == 1
    line = _error_line(capsys)
    assert repr(bad_id) in line and words in line
    assert not out.exists() and victim.read_text() == "precious"


@pytest.mark.parametrize("alias", ["./b0001", "x/../b0001", "B0001"])
def test_ids_that_alias_one_file_are_refused(tmp_path, capsys, alias):
    data = _dataset(tmp_path / "ds", ["b0001", alias])
    out = tmp_path / "out"
    assert main(["detect", "--dataset", str(data), "--out", str(out)]) == 1
    assert repr(alias) in _error_line(capsys)
    assert not out.exists()


def test_a_decompression_bomb_is_one_error_naming_the_image(tmp_path, capsys):
    bomb = huge_png(tmp_path / "bomb.png", 20000, 20000)
    out = tmp_path / "r.json"
    code = main(["detect", str(bomb), str(SAMPLE / "b0001" / "c2.png"), "--calib",
                 str(SAMPLE / "calib.json"), "--out", str(out)])  # fmt: skip
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and len(lines) == 1, lines
    assert lines[0].startswith("fiberbond detect: error: bomb.png: too large to decode safely")
    assert "expected 2452x2056 px" in lines[0] and not out.exists()
