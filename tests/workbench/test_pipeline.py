"""The main job end to end on small synthetic datasets: answers, reuse, stale outputs, sources."""

import json
import shutil

import pytest

from recon.io.calibration_report import read_report
from workbench.cli import main
from workbench.synth.dataset import synth_dataset


@pytest.fixture(scope="module")
def datasets(tmp_path_factory):
    """Two small datasets of different rigs: A (a legal and a triple bond) and B (one).

    A is at half scale: at third scale a pixel of disparity is about 35 µm of depth, and the
    planning margin (3 sigma of the reconstruction's uncertainty) turns A's graspable bond away.
    """
    root = tmp_path_factory.mktemp("pipeline")
    a = synth_dataset(root / "A", n=2, seed=4, scale=0.5, cases=("legal", "triple")).parent
    b = synth_dataset(root / "B", n=1, seed=5, scale=0.3, cases=("legal",)).parent
    return a, b


def _pipeline(dataset, out, *extra):
    return main(["pipeline", str(dataset), "--out", str(out), "--workers", "2", *map(str, extra)])


def _doc(path):
    return json.loads(path.read_text())


def _stamps(folder):
    return {p.name: p.stat().st_mtime_ns for p in sorted(folder.glob("*.json"))}


def test_pipeline_answers_every_bond_and_keeps_finished_work(datasets, tmp_path, capsys):
    a, _ = datasets
    out = tmp_path / "run"
    assert _pipeline(a, out) == 0
    printed = capsys.readouterr().out
    assert f"solved calibration:   {out / 'calib.json'}" in printed
    check = _doc(out / "calibration_check.json")
    assert [f["frame"] for f in check["frames"]] == ["N", "S", "W"]
    for frame in check["frames"]:
        assert max(frame["reprojection_rms_px"].values()) < 0.05  # measured 0.006-0.010
        assert frame["triangulation_rms_um"] < 1.5  # measured 0.2-0.6
    assert check["t_c_error_px"] < 0.05  # measured 0.017
    # Every grid image's detection beside the solved calibration, its count printed.
    report = read_report(out / "calibration_report.json")
    assert report.calib == out / "calib.json" and len(report.detections) == 3 * 64 + 2 * 6
    assert all(d.found and d.dots is not None and d.dots > 16 for d in report.detections)
    assert "grid images: 204, rejected: 0" in printed
    # The answers, bond by bond, with the solved calibration.
    summary = _doc(out / "detect" / "summary.json")
    assert summary["calib"] == str(out / "calib.json") and not summary["errors"]
    first, second = _doc(out / "detect" / "b0001.json"), _doc(out / "detect" / "b0002.json")
    assert first["legal"] is True and first["graspable"] is True and first["reason"] is None
    assert set(first["grasp"]["targets"]) == {"N", "S", "W"}
    assert second["legal"] is False and second["graspable"] is False
    assert second["reason"] in {"end-points", "branch-points"}  # a third fibre crosses
    rows = {r["id"]: r for r in _doc(out / "evaluation.json")["bonds"]}
    assert (rows["b0001"]["truth_legal"], rows["b0001"]["legal"]) == (True, True)
    assert (rows["b0001"]["truth_graspable"], rows["b0001"]["graspable"]) == (True, True)
    assert rows["b0001"]["fiber_dist_um"] < 8.0  # measured 3.4 µm (8 µm pixels)
    assert (rows["b0002"]["truth_legal"], rows["b0002"]["legal"]) == (False, False)
    assert _doc(out / "evaluation.json")["summary"]["legal_agreement"] == 1.0
    assert f"evaluation:           {out / 'evaluation.json'}" in printed
    # The study of the same bonds with the solved calibration, ending in its report.
    assert f"study report:         {out / 'study' / 'report.html'}" in printed
    study = _doc(out / "study" / "summary.json")
    assert (study["bonds"], study["legal"], study["graspable"]) == (2, 1, 1)
    # A second run redoes nothing: the sequence, the solve and every bond are current.
    sequence = a / "calibration" / "sequence.json"
    before = {**_stamps(out), **_stamps(out / "detect"), "seq": sequence.stat().st_mtime_ns}
    studied = _stamps(out / "study" / "results")
    assert _pipeline(a, out) == 0
    after = {**_stamps(out), **_stamps(out / "detect"), "seq": sequence.stat().st_mtime_ns}
    for name in ("calib.json", "calibration_report.json", "b0001.json", "b0002.json", "seq"):
        assert after[name] == before[name], name
    assert _doc(out / "detect" / "summary.json")["resumed"] == 2
    assert _stamps(out / "study" / "results") == studied
    # A solve whose report is lost is done again, so the report always matches calib.json.
    (out / "calibration_report.json").unlink()
    assert _pipeline(a, out) == 0
    assert (out / "calib.json").stat().st_mtime_ns != before["calib.json"]
    assert len(read_report(out / "calibration_report.json").detections) == 204


def test_another_dataset_into_the_same_out_is_redone_from_its_own_inputs(
    datasets, tmp_path, capsys
):
    a, b = datasets
    out = tmp_path / "shared"
    assert _pipeline(a, out) == 0
    assert _pipeline(b, out) == 0
    capsys.readouterr()
    solved = _doc(out / "calib.json")["provenance"]
    sequence = (b / "calibration" / "sequence.json").resolve()
    assert solved["inputs"]["sequence"]["path"] == str(sequence)
    assert _doc(out / "calibration_check.json")["reference"] == str(b / "calib.json")
    assert sorted(p.name for p in (out / "detect").iterdir()) == ["b0001.json", "summary.json"]
    result = _doc(out / "detect" / "b0001.json")
    assert result["provenance"]["inputs"]["C1"]["path"] == str((b / "b0001" / "c1.png").resolve())
    assert [r["id"] for r in _doc(out / "evaluation.json")["bonds"]] == ["b0001"]
    # A bond whose image is broken fails; once the image is fixed the next run picks it up.
    image = b / "b0001" / "c2.png"
    good = image.read_bytes()
    image.write_bytes(good[:3000])
    try:
        assert _pipeline(b, out) == 1
        assert "b0001" in _doc(out / "detect" / "summary.json")["errors"]
        assert not (out / "detect" / "b0001.json").exists()
    finally:
        image.write_bytes(good)
    stamp = (out / "calib.json").stat().st_mtime_ns
    assert _pipeline(b, out) == 0
    assert not _doc(out / "detect" / "summary.json")["errors"]
    assert _doc(out / "detect" / "b0001.json")["legal"] is True
    assert (out / "calib.json").stat().st_mtime_ns == stamp  # its inputs did not change


def test_a_dataset_not_marked_synthetic_is_used_with_its_calibration(datasets, tmp_path, capsys):
    a, _ = datasets
    if not (a / "calibration" / "sequence.json").is_file():  # rendered by the first test
        assert _pipeline(a, tmp_path / "a") == 0
    real = tmp_path / "real"
    shutil.copytree(a, real, ignore=shutil.ignore_patterns("calibration"))
    doc = _doc(real / "dataset.json")
    assert doc.pop("synthetic") is True  # what synth writes
    (real / "dataset.json").write_text(json.dumps(doc))
    out = tmp_path / "out"
    assert _pipeline(real, out) == 0
    printed = capsys.readouterr().out
    assert f"calibration: {real / 'calib.json'} as given" in printed
    assert not (real / "calibration").exists()  # no sequence rendered from it
    assert not (out / "calib.json").exists() and not (out / "calibration_check.json").exists()
    assert _doc(out / "detect" / "summary.json")["calib"] == str(real / "calib.json")
    # A sequence the user names is solved and checked against the dataset's calibration.
    assert _pipeline(real, out, "--sequence", a / "calibration") == 0
    assert "solved calibration:" in capsys.readouterr().out
    assert _doc(out / "calibration_check.json")["reference"] == str(real / "calib.json")
    assert _doc(out / "detect" / "summary.json")["calib"] == str(out / "calib.json")
    assert read_report(out / "calibration_report.json").calib == out / "calib.json"
    # Back to the calibration as given: what the solve wrote is removed, not left to mislead.
    assert _pipeline(real, out) == 0
    for name in ("calib.json", "calibration_check.json", "calibration_report.json"):
        assert not (out / name).exists(), name


def test_a_bad_synthetic_marker_names_the_key(datasets, tmp_path, capsys):
    a, _ = datasets
    copy = tmp_path / "ds"
    shutil.copytree(a, copy, ignore=shutil.ignore_patterns("calibration"))
    doc = _doc(copy / "dataset.json") | {"synthetic": "yes"}
    (copy / "dataset.json").write_text(json.dumps(doc))
    assert _pipeline(copy, tmp_path / "out") == 1
    err = capsys.readouterr().err
    assert "dataset.json: key 'synthetic': expected true or false" in err


def test_an_out_that_is_a_file_is_exit_2_before_any_work(datasets, tmp_path, capsys):
    a, _ = datasets
    out = tmp_path / "taken"
    out.write_text("mine")
    assert _pipeline(a, out) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is a file, not a folder" in err[0] and str(out) in err[0]
    assert out.read_text() == "mine"


def test_pipeline_on_a_missing_dataset_fails_with_one_line(tmp_path, capsys):
    assert main(["pipeline", str(tmp_path / "nowhere"), "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "dataset.json: file does not exist" in err[0]
