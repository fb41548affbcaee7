"""``python -m workbench detect`` end to end on rendered bonds, and every bad input."""

import json
import shutil
import time

import numpy as np
import pytest

from recon.io.images import write_png
from recon.io.result import read_result
from recon.io.truth import read_truth
from recon.reasons import ILLEGAL_REASONS
from workbench.cli import main
from workbench.synth.dataset import synth_dataset

CASES = ("legal", "legal", "triple", "border")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """Four half-size bonds: two legal, a triple and one running off the border."""
    out = tmp_path_factory.mktemp("ds") / "ds"
    synth_dataset(out, n=4, seed=2, scale=0.5, cases=CASES)
    return out


def _detect(capsys, *args):
    start = time.perf_counter()
    code = main(["detect", *map(str, args)])
    captured = capsys.readouterr()
    return code, captured.out, captured.err, time.perf_counter() - start


def _pair(dataset, bond):
    return dataset / bond / "c1.png", dataset / bond / "c2.png"


def _error_line(err):
    lines = err.strip().splitlines()
    assert len(lines) == 1, err  # one line, no traceback
    assert lines[0].startswith("fiberbond detect: error: ")
    return lines[0]


def test_a_legal_pair_is_reconstructed_near_the_truth(dataset, tmp_path, capsys):
    c1, c2 = _pair(dataset, "b0001")
    out, ply = tmp_path / "result.json", tmp_path / "fibres.ply"
    code, stdout, _, _ = _detect(capsys, c1, c2, "--calib", dataset / "calib.json", "--out",
                                 out, "--lineset", ply)  # fmt: skip
    assert code == 0 and str(out) in stdout and ply.is_file()
    result = read_result(out)
    # Legal, but too short for Table I's grasp: graspable false comes with its reason.
    assert result.legal and not result.graspable and result.reason == "no-primary-points"
    assert result.grasp is None and result.alpha_rad is None
    assert result.params["T"] == "auto" and result.params["matcher"] == "epipolar"
    # What preprocessing did, per view: background taken off, noise, the walk's start and end.
    params = result.params
    assert params["background"] == "grid" and params["flat_field"] == []
    assert params["defects_k_sigma"] == 6.0
    for cam in ("C1", "C2"):
        # A clean image: a few hundred pixels at most (on fibre edges) replaced.
        assert 0 <= params["defects_replaced"][cam] < 2000
        assert 0.1 < params["noise_dn"][cam] < 5.0
        assert params["threshold_start_dn"][cam] == np.ceil(5.0 * params["noise_dn"][cam])
        assert params["threshold_dn"][cam] >= params["threshold_start_dn"][cam]
    assert set(result.timing_s) == {"preprocess", "pair", "reconstruct", "grasp", "total"}
    truth = read_truth(dataset / "b0001" / "truth.json")
    assert result.bond_point_um is not None and result.fibers_um is not None
    # Measured 4.0 µm (bond point) and 2.7 / 3.1 µm (medians): about twice that is allowed.
    assert np.linalg.norm(result.bond_point_um - truth.bond_point_um) < 8.0
    for fiber in result.fibers_um.values():
        assert np.linalg.norm(np.diff(fiber, axis=0), axis=1).max() <= 5.0 + 1e-9
        # Every reconstructed point lies near one of the true centrelines.
        true = np.concatenate([f.centerline_um for f in truth.fibers.values()])
        near = np.min(np.linalg.norm(fiber[::10, None] - true[None, ::2], axis=2), axis=1)
        assert np.median(near) < 6.0


@pytest.mark.parametrize(("bond", "reasons"), [("b0003", {"end-points", "branch-points"}),
                                               ("b0004", {"out-of-view"})])  # fmt: skip
def test_three_fibres_and_a_border_bond_are_illegal(dataset, tmp_path, capsys, bond, reasons):
    c1, c2 = _pair(dataset, bond)
    ply = tmp_path / "f.ply"
    code, stdout, _, _ = _detect(capsys, c1, c2, "--calib", dataset / "calib.json", "--out",
                                 tmp_path / "r.json", "--lineset", ply)  # fmt: skip
    result = read_result(tmp_path / "r.json")
    assert code == 0 and not result.legal and result.reason in reasons
    assert "illegal" in stdout and "no line set" in stdout and not ply.exists()


def _images(tmp_path, image):
    c1, c2 = tmp_path / "c1.png", tmp_path / "c2.png"
    write_png(c1, image)
    write_png(c2, image)
    return c1, c2


@pytest.mark.parametrize("kind", ["dark", "saturated", "noise"])
def test_degenerate_pairs_are_illegal_with_a_reason(dataset, tmp_path, capsys, kind):
    shape = (1028, 1226)
    rng = np.random.default_rng(0)
    image = {"dark": np.zeros(shape, np.uint8), "saturated": np.full(shape, 255, np.uint8),
             "noise": rng.integers(0, 256, shape, dtype=np.uint8)}[kind]  # fmt: skip
    c1, c2 = _images(tmp_path, image)
    code, _, _, seconds = _detect(capsys, c1, c2, "--calib", dataset / "calib.json", "--out",
                                  tmp_path / "r.json")  # fmt: skip
    result = read_result(tmp_path / "r.json")
    assert code == 0 and not result.legal and result.reason in ILLEGAL_REASONS
    if kind == "dark":
        assert result.reason == "no-object"
    assert seconds < 10


def test_bad_images_give_one_error_line_naming_the_file(dataset, tmp_path, capsys):
    calib = dataset / "calib.json"
    c1, c2 = _pair(dataset, "b0001")
    out = tmp_path / "r.json"
    cases = {}
    cases["missing"] = (tmp_path / "nope.png", c2, "nope.png")
    truncated = tmp_path / "cut.png"
    truncated.write_bytes(c1.read_bytes()[:5000])
    cases["truncated"] = (truncated, c2, "cut.png")
    small = tmp_path / "small.png"
    write_png(small, np.zeros((100, 120), np.uint8))
    cases["other size"] = (c1, small, "small.png")
    for name, (a, b, shown) in cases.items():
        code, _, err, seconds = _detect(capsys, a, b, "--calib", calib, "--out", out)
        line = _error_line(err)
        assert code == 1 and shown in line, name
        assert seconds < 5
    assert not out.exists()


def test_both_images_off_the_calibration_size(dataset, tmp_path, capsys):
    c1, c2 = _images(tmp_path, np.zeros((200, 300), np.uint8))
    code, _, err, _ = _detect(capsys, c1, c2, "--calib", dataset / "calib.json", "--out",
                              tmp_path / "r.json")  # fmt: skip
    assert code == 1 and "c1.png" in _error_line(err) and "1226x1028" in err


def _bad_calib(dataset, tmp_path, change):
    doc = json.loads((dataset / "calib.json").read_text())
    change(doc)
    path = tmp_path / "calib.json"
    path.write_text(json.dumps(doc))
    return path


@pytest.mark.parametrize(
    ("change", "key"),
    [
        (lambda d: d.__setitem__("format", "fiberbond-calib/9"), "format"),
        (lambda d: d.pop("cameras"), "cameras"),
        (lambda d: d["cameras"]["C2"]["P"].__setitem__("N", [[1, 2, 3]] * 3), "cameras.C2.P.N"),
    ],
)
def test_bad_calibrations_name_file_and_key(dataset, tmp_path, capsys, change, key):
    calib = _bad_calib(dataset, tmp_path, change)
    c1, c2 = _pair(dataset, "b0001")
    code, _, err, seconds = _detect(capsys, c1, c2, "--calib", calib, "--out", tmp_path / "r")
    line = _error_line(err)
    assert code == 1 and "calib.json" in line and f"'{key}'" in line and seconds < 5


def test_a_calibration_that_is_not_json(dataset, tmp_path, capsys):
    calib = tmp_path / "calib.json"
    calib.write_text("P = [1, 2")
    c1, c2 = _pair(dataset, "b0001")
    code, _, err, _ = _detect(capsys, c1, c2, "--calib", calib, "--out", tmp_path / "r.json")
    assert code == 1 and "not valid JSON" in _error_line(err)


def test_config_file_and_flags(dataset, tmp_path, capsys):
    config = tmp_path / "cfg.toml"
    config.write_text("[detect]\nsmooth_z_um = 30.0\n[preprocess]\nT = 28\n")
    c1, c2 = _pair(dataset, "b0002")
    code, _, _, _ = _detect(capsys, c1, c2, "--calib", dataset / "calib.json", "--config",
                            config, "--matcher", "curvature", "--frame", "S", "--out",
                            tmp_path / "r.json")  # fmt: skip
    result = read_result(tmp_path / "r.json")
    assert code == 0 and result.frame == "S"
    assert result.params["smooth_z_um"] == 30.0 and result.params["T"] == 28
    assert result.params["matcher"] == "curvature"
    config.write_text("[detect]\nsmooth_zz_um = 30.0\n")
    code, _, err, _ = _detect(capsys, c1, c2, "--calib", dataset / "calib.json", "--config",
                              config, "--out", tmp_path / "r2.json")  # fmt: skip
    assert code == 1 and "smooth_zz_um" in _error_line(err) and "cfg.toml" in err


def test_dataset_mode_writes_every_bond_and_survives_a_bad_one(dataset, tmp_path, capsys):
    copy = tmp_path / "ds"
    shutil.copytree(dataset, copy)
    bad = copy / "b0002" / "c2.png"
    bad.write_bytes(bad.read_bytes()[:3000])
    out = tmp_path / "out"
    code, stdout, _, _ = _detect(capsys, "--dataset", copy, "--out", out)
    assert code == 1  # one bond had bad input
    names = [f"b000{i}.json" for i in (1, 3, 4)] + ["summary.json"]
    assert sorted(p.name for p in out.iterdir()) == names
    assert "4 bonds" in stdout and "1 errors" in stdout
    summary = json.loads((out / "summary.json").read_text())
    assert list(summary["errors"]) == ["b0002"] and "c2.png" in summary["errors"]["b0002"]
    assert summary["legal"] + summary["illegal"] == 3
    assert read_result(out / "b0001.json").legal
    assert read_result(out / "b0004.json").reason == "out-of-view"
