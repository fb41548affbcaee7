"""The main job end to end on a small synthetic dataset."""

import json

from workbench.cli import main
from workbench.synth.dataset import synth_dataset


def test_pipeline_calibrates_checks_and_skips_finished_work(tmp_path, capsys):
    dataset = synth_dataset(tmp_path / "data", n=2, seed=4, scale=0.3, cases=("legal",))
    out = tmp_path / "run"
    assert main(["pipeline", str(dataset.parent), "--out", str(out), "--workers", "1"]) == 0
    printed = capsys.readouterr().out
    assert f"solved calibration:   {out / 'calib.json'}" in printed
    check = json.loads((out / "calibration_check.json").read_text())
    assert [f["frame"] for f in check["frames"]] == ["N", "S", "W"]
    for frame in check["frames"]:
        assert max(frame["reprojection_rms_px"].values()) < 0.2
        assert frame["triangulation_rms_um"] < 5.0  # 0.3-scale pixels are 8 µm wide
    assert check["t_c_error_px"] < 0.5
    # Detection with the solved calibration, scored against the truth.
    summary = json.loads((out / "detect" / "summary.json").read_text())
    assert summary["calib"] == str(out / "calib.json")
    assert summary["legal"] + summary["illegal"] == 2 and not summary["errors"]
    evaluation = json.loads((out / "evaluation.json").read_text())
    assert [r["id"] for r in evaluation["bonds"]] == ["b0001", "b0002"]
    assert evaluation["summary"]["legal_agreement"] is not None
    assert f"evaluation:           {out / 'evaluation.json'}" in printed
    # The study of the same bonds with the solved calibration, ending in its report.
    assert f"study report:         {out / 'study' / 'report.html'}" in printed
    study = json.loads((out / "study" / "summary.json").read_text())
    assert (study["bonds"], study["legal"]) == (2, summary["legal"])
    row_stamp = (out / "study" / "rows" / "b0001.json").stat().st_mtime_ns
    # A second run reuses the sequence and the solved calibration.
    stamp = (out / "calib.json").stat().st_mtime_ns
    assert main(["pipeline", str(dataset.parent), "--out", str(out), "--workers", "1"]) == 0
    assert (out / "calib.json").stat().st_mtime_ns == stamp
    assert (out / "study" / "rows" / "b0001.json").stat().st_mtime_ns == row_stamp


def test_pipeline_on_a_missing_dataset_fails_with_one_line(tmp_path, capsys):
    assert main(["pipeline", str(tmp_path / "nowhere"), "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "dataset.json: file does not exist" in err[0]
