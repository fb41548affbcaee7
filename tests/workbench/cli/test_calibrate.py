"""``synth-calibration`` then ``calibrate``, end to end through the CLI on a reduced scale."""

import json
import shutil

import cv2
import numpy as np
import pytest

from recon.camera import project
from recon.io.calib import CAMERAS, read_calib
from recon.io.calibration_report import read_report
from workbench.cli import main
from workbench.synth.calibration_scene import transfer_points


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("calibration")
    seq = out / "seq"
    assert main(["synth-calibration", str(seq), "--scale", "0.3", "--seed", "4"]) == 0
    lost = seq / "S" / "c2_04.png"
    cv2.imwrite(str(lost), np.zeros(cv2.imread(str(lost), cv2.IMREAD_UNCHANGED).shape, np.uint8))
    return seq, out / "calib.json"


def test_calibrate_writes_calib_and_prints_the_report(run, capsys):
    seq, calib_path = run
    assert main(["calibrate", str(seq), "--out", str(calib_path), "--workers", "2"]) == 0
    printed = capsys.readouterr().out
    for cam in CAMERAS:
        for frame in ("N", "S", "W"):
            n = 31 if (cam, frame) == ("C2", "S") else 32
            assert f"{cam:<6} {frame:<5} {n:>6}" in printed
    assert "rejected: 1" in printed and "S/c2_04.png: no-dots" in printed
    assert f"wrote {calib_path}" in printed
    solved, truth = read_calib(calib_path), read_calib(seq / "calib_true.json")
    assert solved.frames == ("N", "S", "W")
    assert solved.image_size == truth.image_size
    rng = np.random.default_rng(0)
    assert truth.stage is not None and solved.stage is not None
    for frame in solved.frames:
        np.testing.assert_array_equal(solved.tool_offset_um(frame), truth.tool_offset_um(frame))
        for cam in CAMERAS:
            assert solved.reprojection_rms_px[cam][frame] < 0.2
        # Held-out points above the sample plane, through the truth into this frame.
        stage_pts = (
            truth.stage.point_um
            + np.c_[rng.uniform(-1800, 1800, (200, 2)), rng.uniform(0, 1500, 200)]
        )
        X = transfer_points(truth, truth.stage.frame, frame, stage_pts)
        for cam in CAMERAS:
            err = project(solved.P[cam][frame], X) - project(truth.P[cam][frame], X)
            assert np.sqrt(np.mean(np.sum(err**2, axis=1))) < 0.2
    assert solved.zoom == truth.zoom
    assert np.linalg.norm(solved.t_c_px - truth.t_c_px) < 0.5
    assert np.linalg.norm(solved.stage.point_um - truth.stage.point_um) < 5.0
    report = solved.extra["calibration_report"]
    assert report["rejected_images"] == [{"image": "S/c2_04.png", "reason": "no-dots"}]
    assert report["config"]["warn_rms_px"] == 0.2
    # Beside calib.json, every image's detection: the rejected one with why.
    full = read_report(calib_path.parent / "calibration_report.json")
    assert full.calib == calib_path and full.sequence == seq / "sequence.json"
    assert len(full.detections) == 3 * 64 + 2 * 6
    assert [(d.image, d.reason) for d in full.rejected] == [(seq / "S" / "c2_04.png", "no-dots")]
    kept = next(d for d in full.detections if d.image == seq / "N" / "c1_00.png")
    assert kept.found and kept.dots == 17 and kept.missing.shape == (0, 2)
    assert kept.origin_px is not None and kept.fit_rms_px is not None and kept.fit_rms_px < 0.1


def test_too_few_correspondences_fail_naming_the_rejected_images(run, tmp_path, capsys):
    seq, _ = run
    copy = tmp_path / "seq"
    shutil.copytree(seq, copy)
    for k in range(27):
        path = copy / "N" / f"c1_{k:02d}.png"
        image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        cv2.imwrite(str(path), np.zeros_like(image))
    out = tmp_path / "calib.json"
    assert main(["calibrate", str(copy), "--out", str(out), "--workers", "1"]) == 1
    err = capsys.readouterr().err
    assert "camera C1" in err and "5 correspondences" in err
    assert "N/c1_00.png (no-dots" in err and "N/c1_26.png" in err and "N/c1_27.png" not in err
    assert not out.exists()


def test_missing_sequence_is_a_clear_error(tmp_path, capsys):
    assert main(["calibrate", str(tmp_path), "--out", str(tmp_path / "c.json")]) == 1
    err = capsys.readouterr().err
    assert "sequence.json" in err and "does not exist" in err
    assert not (tmp_path / "c.json").exists()


def test_bad_flags_are_usage_errors(tmp_path):
    with pytest.raises(SystemExit) as info:
        main(["synth-calibration", str(tmp_path), "--scale", "-1"])
    assert info.value.code == 2
    with pytest.raises(SystemExit) as info:
        main(["calibrate", str(tmp_path), "--workers", "0"])
    assert info.value.code == 2
    for flag, value in (("--vignetting", "1.5"), ("--dust", "-2"), ("--noise-dn", "-1")):
        with pytest.raises(SystemExit) as info:
            main(["synth-calibration", str(tmp_path), flag, value])
        assert info.value.code == 2


@pytest.mark.parametrize("workers", ["1", "2"])
def test_a_truncated_grid_image_is_one_error_naming_it_in_the_pool_too(
    run, tmp_path, capsys, workers
):
    seq = tmp_path / "seq"
    shutil.copytree(run[0], seq)
    bad = seq / "W" / "c1_07.png"
    bad.write_bytes(bad.read_bytes()[:2000])
    out = tmp_path / "calib.json"
    assert main(["calibrate", str(seq), "--out", str(out), "--workers", workers]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err  # one line, no BrokenProcessPool traceback
    assert err[0].startswith("fiberbond calibrate: error: c1_07.png: ") and str(bad) in err[0]
    assert not out.exists()


def _swap_cameras(value):
    if isinstance(value, dict):
        if set(value) == {"C1", "C2"}:
            return {"C1": value["C2"], "C2": value["C1"]}
        return {k: _swap_cameras(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_swap_cameras(v) for v in value]
    return value


def test_cameras_swapped_in_the_sequence_are_warned_of(run, tmp_path, capsys):
    seq, calib_path = run
    if not calib_path.is_file():
        assert main(["calibrate", str(seq), "--out", str(calib_path)]) == 0
    reference = seq / "calib_true.json"
    assert main(["calibrate", str(seq), "--out", str(tmp_path / "same.json"), "--reference",
                 str(reference)]) == 0  # fmt: skip
    assert "mirrored" not in capsys.readouterr().out
    swapped = seq / "sequence_swapped.json"
    swapped.write_text(json.dumps(_swap_cameras(json.loads((seq / "sequence.json").read_text()))))
    try:
        out = tmp_path / "swapped.json"
        assert main(["calibrate", str(swapped), "--out", str(out), "--reference",
                     str(reference)]) == 0  # fmt: skip
    finally:
        swapped.unlink()
    printed = capsys.readouterr().out
    assert f"WARNING: the solved cameras are mirrored against {reference}" in printed
    assert out.is_file()  # still written: the user may mean it
