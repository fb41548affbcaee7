"""calibration_report.json: what was written is read back, and one clear error per fault."""

import json
import typing

import numpy as np
import pytest

from recon.calibration.grid import GRIPPER_LAYOUTS, BlobReason, GridReason, detect_grid
from recon.calibration.run import CalibrationReport, MatrixReport, Rejection
from recon.camera import project
from recon.errors import FormatError
from recon.io.calibration_report import (
    BLOB_REASONS,
    GRID_REASONS,
    read_report,
    write_report,
)
from workbench.synth.calibration_scene import DotPattern, ImageStyle, render_image
from workbench.synth.rig import random_rig


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    """A report of three real detections: a grid found, one beside a stray blob, one empty."""
    rig = random_rig(np.random.default_rng(5), scale=0.4)
    layout = GRIPPER_LAYOUTS["N"]
    pattern = DotPattern(layout, rig.to_frame("N", np.zeros((1, 3)))[0], np.eye(3)[:2])
    rng = np.random.default_rng(2)
    image = render_image(rig.image_size, rig.P("C1", "N"), [pattern], rng, style=ImageStyle())
    # A bright streak 1.5 pitches beside the grid: ignored, not a dot.
    beside = pattern.origin_um - 1.5 * layout.pitch_um * pattern.axes[1]
    u, v = project(rig.P("C1", "N"), beside[None])[0].astype(int)
    smeared = image.copy()
    smeared[v - 15 : v + 15, u - 2 : u + 2] = 200
    root = tmp_path_factory.mktemp("report")
    found = detect_grid(image, layout)
    streak = detect_grid(smeared, layout)
    empty = detect_grid(np.zeros_like(image), layout)
    assert found.found and streak.found and empty.reason == "no-dots"
    assert any(b.reason == "shape" for b in streak.ignored)
    paths = [root / "seq" / "N" / f"c1_{k:02d}.png" for k in range(3)]
    detections = dict(zip(paths, (found, streak, empty), strict=True))
    solved = CalibrationReport(
        calibration=rig.calibration(),
        matrices=(
            MatrixReport("C1", "N", 31, 0.021, 0.05),
            MatrixReport("C2", "N", 32, 0.018, 0.04),
        ),
        rejections=(Rejection(paths[2], "no-dots", empty.detail),),
        stage_fit=None,
        n_images=3,
        detections=detections,
        source=root / "seq" / "sequence.json",
    )
    path = write_report(
        root / "out" / "calibration_report.json", solved, calib=root / "out" / "calib.json"
    )
    return path, detections


def test_the_reasons_are_the_detectors(report):
    assert GRID_REASONS == typing.get_args(GridReason)
    assert BLOB_REASONS == typing.get_args(BlobReason)


def test_round_trip_of_real_detections(report):
    path, detections = report
    got = read_report(path)
    root = path.parent.parent
    assert got.source == path
    assert got.sequence is not None and got.sequence.resolve() == (root / "seq" / "sequence.json")
    assert got.calib == path.parent / "calib.json"
    assert [(m.camera, m.frame, m.points) for m in got.matrices] == [
        ("C1", "N", 31),
        ("C2", "N", 32),
    ]
    assert got.stage_axis_rms_um is None and got.config is None
    assert len(got.detections) == 3 and [d.image.name for d in got.rejected] == ["c1_02.png"]
    for entry, (image, want) in zip(got.detections, sorted(detections.items()), strict=True):
        assert entry.image.resolve() == image and entry.found is want.found
        assert [b.reason for b in entry.ignored_blobs] == [b.reason for b in want.ignored]
        for b, w in zip(entry.ignored_blobs, want.ignored, strict=True):
            assert b.centre_px == pytest.approx(w.centre_px) and b.diameter_px == w.diameter_px
        if want.found:
            assert entry.origin_px is not None and entry.fit_rms_px is not None
            np.testing.assert_allclose(entry.origin_px, want.origin_px, atol=1e-9)
            assert entry.dots == len(want.index) and entry.missing.shape == (0, 2)
            assert entry.fit_rms_px == pytest.approx(want.fit_rms_px)
        else:
            assert (entry.reason, entry.detail) == (want.reason, want.detail)
            assert entry.origin_px is None and entry.dots is None


def test_missing_dots_are_read_as_grid_indices(report, tmp_path):
    path, _ = report
    doc = json.loads(path.read_text())
    doc["detections"][0]["missing"] = [[2, 5], [0, 3]]
    copy = tmp_path / "calibration_report.json"
    copy.write_text(json.dumps(doc))
    missing = read_report(copy).detections[0].missing
    assert missing.dtype == np.int64
    np.testing.assert_array_equal(missing, [[2, 5], [0, 3]])


def _found(doc):
    return next(d for d in doc["detections"] if d["found"])


@pytest.mark.parametrize(
    ("edit", "key", "words"),
    [
        (lambda d: d.update(format="fiberbond-calibration-report/2"), "format", "major"),
        (lambda d: d.update(images=4), "images", "says 4 images but 'detections' lists 3"),
        (lambda d: d.update(rejected=0), "rejected", "says 0 rejected but 'detections' holds 1"),
        (lambda d: d["matrices"][1].update(camera="C3"), "matrices[1].camera", "expected one of"),
        (lambda d: d["matrices"][0].update(points=2.5), "matrices[0].points", "whole number"),
        (lambda d: d.update(stage_axis_rms_um=-0.1), "stage_axis_rms_um", ">= 0"),
        (lambda d: d["detections"][2].update(reason="blurred"), "detections[2].reason",
         "expected one of"),
        (lambda d: d["detections"][2].pop("detail"), "detections[2].detail", "missing"),
        (lambda d: d["detections"][0].pop("origin_px"), "detections[0].origin_px", "missing"),
        (lambda d: d["detections"][0].update(found=1), "detections[0].found", "true or false"),
        (lambda d: d["detections"][0].update(missing=[[1.5, 0]]), "detections[0].missing",
         "whole numbers"),
        (lambda d: d["detections"][1]["ignored_blobs"][0].update(reason="dust"),
         "detections[1].ignored_blobs[0].reason", "expected one of"),
        (lambda d: d["detections"][1]["ignored_blobs"][0].update(centre_px=[1.0]),
         "detections[1].ignored_blobs[0].centre_px", "expected a 2 array"),
        (lambda d: d.update(config=[]), "config", "expected an object"),
    ],
)  # fmt: skip
def test_a_bad_report_names_the_file_and_key(report, tmp_path, edit, key, words):
    path, _ = report
    doc = json.loads(path.read_text())
    assert doc["detections"][1]["ignored_blobs"] and not doc["detections"][2]["found"]
    edit(doc)
    bad = tmp_path / "calibration_report.json"
    bad.write_text(json.dumps(doc))
    with pytest.raises(FormatError, match=words) as info:
        read_report(bad)
    assert info.value.key == key and info.value.path == bad


def test_a_report_that_is_no_json_object_is_one_error(tmp_path):
    bad = tmp_path / "calibration_report.json"
    bad.write_text("[1, 2]")
    with pytest.raises(FormatError, match="JSON object") as info:
        read_report(bad)
    assert info.value.path == bad
