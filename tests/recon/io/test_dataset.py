"""dataset.json: round trip with relative paths, and named errors for bad or missing entries."""

import json
from dataclasses import replace

import pytest

from recon.errors import FormatError
from recon.io.dataset import BondEntry, Dataset, FlatFieldFrames, read_dataset, write_dataset


@pytest.fixture()
def folder(tmp_path):
    (tmp_path / "calib.json").write_text("{}")
    for bond in ("b0001", "b0002"):
        (tmp_path / bond).mkdir()
        for name in ("c1.png", "c2.png", "truth.json"):
            (tmp_path / bond / name).write_bytes(b"x")
    return tmp_path


def _dataset(folder):
    return Dataset(
        name="sample",
        calib=folder / "calib.json",
        bonds=tuple(
            BondEntry(
                id=b,
                images={"C1": folder / b / "c1.png", "C2": folder / b / "c2.png"},
                truth=folder / b / "truth.json" if b == "b0001" else None,
            )
            for b in ("b0001", "b0002")
        ),
        extra={"made_by": "test"},
    )


def test_round_trip_relative_paths(folder):
    path = write_dataset(folder / "dataset.json", _dataset(folder))
    doc = json.loads(path.read_text())
    assert doc["format"] == "fiberbond-dataset/1"
    assert doc["calib"] == "calib.json"
    assert doc["bonds"][0] == {
        "id": "b0001",
        "images": {"C1": "b0001/c1.png", "C2": "b0001/c2.png"},
        "truth": "b0001/truth.json",
    }
    assert "truth" not in doc["bonds"][1]
    back = read_dataset(path)
    assert back.name == "sample" and back.extra == {"made_by": "test"}
    assert [b.id for b in back.bonds] == ["b0001", "b0002"]
    assert back.bond("b0001").images["C2"].resolve() == (folder / "b0001" / "c2.png").resolve()
    assert back.bond("b0001").truth is not None and back.bond("b0002").truth is None
    with pytest.raises(KeyError):
        back.bond("b9999")


def test_reads_from_another_working_directory(folder, monkeypatch, tmp_path_factory):
    path = write_dataset(folder / "dataset.json", _dataset(folder))
    monkeypatch.chdir(tmp_path_factory.mktemp("elsewhere"))
    assert read_dataset(path).bonds[1].images["C1"].is_file()


@pytest.mark.parametrize(
    ("edit", "key", "message"),
    [
        (lambda d: d.update(format="fiberbond-dataset/9"), "format", "unknown major version"),
        (lambda d: d.pop("name"), "name", "missing"),
        (lambda d: d.update(calib="nope.json"), "calib", "does not exist: nope.json"),
        (lambda d: d.update(bonds={}), "bonds", "expected an array"),
        (lambda d: d["bonds"][1].pop("id"), "bonds[1].id", "missing"),
        (lambda d: d["bonds"][1].update(id="b0001"), "bonds[1].id", "duplicate"),
        # Ids are safe file names (results are OUT/<id>.json) that cannot alias each other.
        (lambda d: d["bonds"][1].update(id="B0001"), "bonds[1].id", "duplicate bond id 'B0001'"),
        (lambda d: d["bonds"][1].update(id="../../victim"), "bonds[1].id", "does not match"),
        (lambda d: d["bonds"][1].update(id="/abs/path"), "bonds[1].id", "does not match"),
        (lambda d: d["bonds"][1].update(id="./b0001"), "bonds[1].id", "does not match"),
        (lambda d: d["bonds"][1].update(id="x/../b0001"), "bonds[1].id", "does not match"),
        (lambda d: d["bonds"][1].update(id="a\\b"), "bonds[1].id", "does not match"),
        (lambda d: d["bonds"][1].update(id=".hidden"), "bonds[1].id", "does not match"),
        (lambda d: d["bonds"][1].update(id=""), "bonds[1].id", "does not match"),
        (lambda d: d["bonds"][1].update(id="b..1"), "bonds[1].id", "no '..'"),
        (lambda d: d["bonds"][1].update(id="summary"), "bonds[1].id", "not summary"),
        (lambda d: d["bonds"][1].update(id="Summary"), "bonds[1].id", "not summary"),
        (lambda d: d["bonds"][1].update(id=7), "bonds[1].id", "expected a string"),
        (lambda d: d.update(flat_field=[]), "flat_field", "expected an object"),
        (lambda d: d.update(flat_field={}), "flat_field", "at least one camera"),
        (lambda d: d.update(flat_field={"C3": {}}), "flat_field.C3", "unknown camera"),
        (
            lambda d: d.update(flat_field={"C1": {"dark": "b0001/c1.png"}}),
            "flat_field.C1.flat",
            "missing",
        ),
        (
            lambda d: d.update(flat_field={"C1": {"dark": "b0001/c1.png", "flat": "ff.png"}}),
            "flat_field.C1.flat",
            "does not exist: ff.png",
        ),
        (lambda d: d["bonds"][0]["images"].pop("C2"), "bonds[0].images.C2", "missing"),
        (
            lambda d: d["bonds"][1]["images"].update(C1="b0002/gone.png"),
            "bonds[1].images.C1",
            "does not exist: b0002/gone.png",
        ),
        (lambda d: d["bonds"][0].update(truth=3), "bonds[0].truth", "expected a string"),
        (
            lambda d: d["bonds"][0].update(sweep="b0001/sweep.json"),
            "bonds[0].sweep",
            "does not exist",
        ),
    ],
)
def test_bad_files_name_the_key(folder, edit, key, message):
    path = write_dataset(folder / "dataset.json", _dataset(folder))
    doc = json.loads(path.read_text())
    edit(doc)
    path.write_text(json.dumps(doc))
    with pytest.raises(FormatError, match=message) as info:
        read_dataset(path)
    assert info.value.key == key
    assert info.value.path == path


def test_flat_field_frames_round_trip(folder):
    (folder / "ff").mkdir()
    for name in ("c1_dark.png", "c1_flat.png", "c2_dark.png", "c2_flat.png"):
        (folder / "ff" / name).write_bytes(b"x")
    frames = {
        cam: FlatFieldFrames(
            dark=folder / "ff" / f"{c}_dark.png", flat=folder / "ff" / f"{c}_flat.png"
        )
        for cam, c in (("C1", "c1"), ("C2", "c2"))
    }
    path = write_dataset(folder / "dataset.json", replace(_dataset(folder), flat_field=frames))
    doc = json.loads(path.read_text())
    assert doc["flat_field"]["C2"] == {"dark": "ff/c2_dark.png", "flat": "ff/c2_flat.png"}
    dataset = read_dataset(path)
    assert dataset.flat_field is not None and set(dataset.flat_field) == {"C1", "C2"}
    assert dataset.flat_field["C1"].flat.samefile(folder / "ff" / "c1_flat.png")
    assert dataset.flat_field["C2"].dark.samefile(folder / "ff" / "c2_dark.png")
    assert "flat_field" not in dataset.extra
    assert read_dataset(write_dataset(path, _dataset(folder))).flat_field is None


def test_bad_json(folder):
    path = folder / "dataset.json"
    path.write_text("[1, 2")
    with pytest.raises(FormatError, match="not valid JSON"):
        read_dataset(path)
