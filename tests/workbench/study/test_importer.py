"""``dataset import``: captured pairs by name or CSV, 8 and 16 bit, sizes checked first."""

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from recon.io.dataset import read_dataset
from recon.io.images import read_image
from workbench.cli import main

W, H = 64, 48
ROOT = Path(__file__).resolve().parents[3]


@pytest.fixture
def calib(tmp_path):
    """The sample calibration with a small image size (the size is what import checks)."""
    doc = json.loads((ROOT / "datasets" / "sample" / "calib.json").read_text(encoding="utf-8"))
    doc["image_size"] = [W, H]
    path = tmp_path / "calib.json"
    path.write_text(json.dumps(doc))
    return path


def _images(seed, dtype=np.uint8, size=(W, H), top=255):
    rng = np.random.default_rng(seed)
    return [rng.integers(0, top + 1, (size[1], size[0])).astype(dtype) for _ in range(2)]


def _write(folder, bond_id, images, ext):
    folder.mkdir(exist_ok=True)
    for camera, image in zip(("C1", "C2"), images, strict=True):
        assert cv2.imwrite(str(folder / f"{bond_id}_{camera}.{ext}"), image)


def test_a_folder_of_8_and_16_bit_pairs_becomes_a_dataset(tmp_path, calib, capsys):
    src = tmp_path / "captures"
    eight, sixteen = _images(1), _images(2, np.uint16, top=65535)
    _write(src, "bond-01", eight, "png")
    _write(src, "bond-02", sixteen, "tif")
    (src / "notes.txt").write_text("not an image")
    out = tmp_path / "ds"
    assert main(["dataset", "import", str(src), "--calib", str(calib), "--out", str(out)]) == 0
    assert "2 bonds" in capsys.readouterr().out
    dataset = read_dataset(out / "dataset.json")
    assert [b.id for b in dataset.bonds] == ["bond-01", "bond-02"]
    assert dataset.calib == out / "calib.json"
    first, second = dataset.bonds
    np.testing.assert_array_equal(read_image(first.images["C1"], size=(W, H)), eight[0])
    np.testing.assert_array_equal(read_image(second.images["C2"]), sixteen[1] >> 8)


def test_12_bit_images_in_16_bit_files_use_their_whole_range(tmp_path, calib):
    src = tmp_path / "captures"
    twelve = _images(3, np.uint16, top=4095)
    _write(src, "b1", twelve, "png")
    out = tmp_path / "ds"
    args = ["dataset", "import", str(src), "--calib", str(calib), "--out", str(out)]
    assert main([*args, "--bits", "12"]) == 0
    image = read_image(read_dataset(out / "dataset.json").bonds[0].images["C1"])
    np.testing.assert_array_equal(image, twelve[0] >> 4)
    twelve[0][0, 0] = 5000  # does not fit 12 bits: refused, not clipped
    _write(src, "b1", twelve, "png")
    assert main([*args, "--bits", "12"]) == 1


def test_a_pair_whose_size_does_not_match_the_calibration_is_refused(tmp_path, calib, capsys):
    src = tmp_path / "captures"
    _write(src, "a", _images(4), "png")
    _write(src, "b", _images(5, size=(W + 2, H)), "png")
    out = tmp_path / "ds"
    assert main(["dataset", "import", str(src), "--calib", str(calib), "--out", str(out)]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "b_C1.png" in err
    assert f"{W + 2}x{H}" in err and f"{W}x{H}" in err
    assert not out.exists()  # checked before anything is written


def test_an_image_without_its_partner_is_refused(tmp_path, calib, capsys):
    src = tmp_path / "captures"
    _write(src, "a", _images(6), "png")
    (src / "a_C2.png").unlink()
    assert main(["dataset", "import", str(src), "--calib", str(calib), "--out",
                 str(tmp_path / "ds")]) == 1  # fmt: skip
    assert "no C2 image" in capsys.readouterr().err


def test_a_csv_lists_pairs_relative_to_itself(tmp_path, calib):
    src = tmp_path / "raw"
    images = _images(7)
    src.mkdir()
    cv2.imwrite(str(src / "left.png"), images[0])
    cv2.imwrite(str(src / "right.png"), images[1])
    listing = tmp_path / "pairs.csv"
    listing.write_text("id,C1,C2\nx7,raw/left.png,raw/right.png\n")
    out = tmp_path / "ds"
    assert main(["dataset", "import", str(listing), "--calib", str(calib), "--out", str(out)]) == 0
    bond = read_dataset(out / "dataset.json").bonds[0]
    assert bond.id == "x7"
    np.testing.assert_array_equal(read_image(bond.images["C2"]), images[1])
    listing.write_text("name,left,right\nx7,raw/left.png,raw/right.png\n")
    assert main(["dataset", "import", str(listing), "--calib", str(calib), "--out", str(out)]) == 1


@pytest.mark.parametrize("bad_id", ["../up", "summary", ".hidden", "a b"])
def test_ids_that_are_not_safe_file_names_are_refused(tmp_path, calib, capsys, bad_id):
    src = tmp_path / "raw"
    src.mkdir()
    images = _images(8)
    cv2.imwrite(str(src / "left.png"), images[0])
    cv2.imwrite(str(src / "right.png"), images[1])
    listing = tmp_path / "pairs.csv"
    listing.write_text(
        f"id,C1,C2\nok1,raw/left.png,raw/right.png\n{bad_id},raw/left.png,raw/right.png\n"
    )
    out = tmp_path / "ds"
    assert main(["dataset", "import", str(listing), "--calib", str(calib), "--out", str(out)]) == 1
    assert repr(bad_id) in capsys.readouterr().err
    assert not out.exists()
