"""calib.json: round trip, and one clear error naming file and key for every malformed file."""

import json

import numpy as np
import pytest

from recon.errors import FormatError
from recon.io.calib import read_calib, write_calib
from workbench.synth.rig import random_rig


@pytest.fixture()
def calib_doc(tmp_path):
    calib = random_rig(np.random.default_rng(3), scale=0.5).calibration()
    path = write_calib(tmp_path / "calib.json", calib)
    return path, json.loads(path.read_text())


def test_round_trip_keeps_every_field_and_extra_keys(calib_doc, tmp_path):
    path, doc = calib_doc
    doc["operator"] = "kept"
    doc["reprojection_rms_px"] = {"C1": {"N": 0.12}}
    path.write_text(json.dumps(doc))
    calib = read_calib(path)
    again = read_calib(write_calib(tmp_path / "again.json", calib))
    assert again.image_size == (1226, 1028)
    assert again.frames == ("N", "S", "W")
    for cam in ("C1", "C2"):
        for frame in again.frames:
            np.testing.assert_array_equal(again.P[cam][frame], calib.P[cam][frame])
    np.testing.assert_array_equal(again.t_c_px, calib.t_c_px)
    assert again.stage is not None and calib.stage is not None
    assert again.stage.frame == calib.stage.frame
    np.testing.assert_array_equal(again.stage.point_um, calib.stage.point_um)
    np.testing.assert_allclose(again.stage.direction, calib.stage.direction, atol=1e-15)
    assert set(again.tool_offsets_um) == {"N", "S", "W"}
    for frame, offset in calib.tool_offsets_um.items():
        np.testing.assert_array_equal(again.tool_offsets_um[frame], offset)
    assert again.reprojection_rms_px == {"C1": {"N": 0.12}}
    assert again.extra == {"operator": "kept"}
    assert again.zoom == calib.zoom
    assert 4.5 < again.pixel_size_um() < 5.3  # half-resolution pixels of a ~6 mm field


def _broken(doc, edit):
    doc = json.loads(json.dumps(doc))
    edit(doc)
    return doc


def _set(path_keys, value):
    def edit(doc):
        node = doc
        for key in path_keys[:-1]:
            node = node[key]
        node[path_keys[-1]] = value

    return edit


@pytest.mark.parametrize(
    ("edit", "key", "words"),
    [
        (lambda d: d.pop("cameras"), "cameras", "missing"),
        (_set(["format"], "fiberbond-calib/2"), "format", "unknown major version"),
        (_set(["format"], "fiberbond-dataset/1"), "format", "expected a 'fiberbond-calib'"),
        (_set(["cameras", "C1", "P", "N"], [[1, 2, 3]] * 3), "cameras.C1.P.N", "3x4"),
        (_set(["cameras", "C2", "P", "N"], [[0, 0, 0, 0]] * 3), "cameras.C2.P.N", "singular"),
        (lambda d: d["cameras"].pop("C2"), "cameras.C2", "missing"),
        (_set(["image_size"], [2452]), "image_size", "expected a 2"),
        (_set(["t_c"], "left"), "t_c", "array of numbers"),
        (_set(["stage", "axis_dir"], [0, 0, 0]), "stage.axis_dir", "zero vector"),
        (_set(["tool_offsets", "Q"], [0, 0, 0]), "tool_offsets.Q", "unknown frame"),
        (_set(["zoom"], "2x"), "zoom", "finite number"),
        # Types: booleans are not numbers, and optional objects must be objects.
        (_set(["cameras", "C1", "P", "N", 0, 0], True), "cameras.C1.P.N", "array of numbers"),
        (_set(["t_c"], [True, 3.0]), "t_c", "array of numbers"),
        (_set(["zoom"], True), "zoom", "finite number"),
        (_set(["image_size"], [True, 1028]), "image_size", "array of numbers"),
        (_set(["reprojection_rms_px"], [0.1, 0.2]), "reprojection_rms_px", "expected an object"),
        (_set(["reprojection_rms_px"], {"C1": [0.1]}), "reprojection_rms_px.C1", "an object"),
        (_set(["reprojection_rms_px"], {"C3": {"N": 0.1}}), "reprojection_rms_px.C3", "camera"),
        (_set(["reprojection_rms_px"], {"C1": {"N": -0.1}}), "reprojection_rms_px.C1.N", ">= 0"),
        (_set(["tool_offsets"], [[0, 0, 0]]), "tool_offsets", "expected an object"),
        (_set(["stage"], [1, 2]), "stage", "expected an object"),
        (_set(["stage", "frame"], ["N"]), "stage.frame", "expected a string"),
        # Ranges: a magnification is positive, magnitudes are physical.
        (_set(["zoom"], -2.0), "zoom", "> 0"),
        (_set(["zoom"], 0), "zoom", "> 0"),
        (_set(["zoom"], 1e9), "zoom", "<= 100"),
        (_set(["t_c"], [1e300, 0.0]), "t_c", "smaller than the image"),
        (_set(["t_c"], [0.0, 2000.0]), "t_c", "smaller than the image"),
        (_set(["image_size"], [0, 1028]), "image_size", "whole numbers from 1"),
        (_set(["image_size"], [1226.5, 1028]), "image_size", "whole numbers from 1"),
        (_set(["image_size"], [10**9, 1028]), "image_size", "whole numbers from 1"),
        (_set(["tool_offsets", "N"], [0, 0, 1e300]), "tool_offsets.N", "at most 1e+06"),
        (_set(["stage", "axis_point"], [0, -1e12, 0]), "stage.axis_point", "at most 1e+06"),
        (_set(["cameras", "C1", "P", "N", 2, 3], 1e300), "cameras.C1.P.N", "at most 1e+15"),
    ],
)
def test_malformed_calibration_names_file_and_key(calib_doc, tmp_path, edit, key, words):
    _, doc = calib_doc
    bad = tmp_path / "bad-calib.json"
    bad.write_text(json.dumps(_broken(doc, edit)))
    with pytest.raises(FormatError) as info:
        read_calib(bad)
    message = str(info.value)
    assert message.startswith("bad-calib.json: ")
    assert f"key '{key}'" in message
    assert words in message


def test_not_json_and_missing_file(tmp_path):
    bad = tmp_path / "calib.json"
    bad.write_text("{not json")
    with pytest.raises(FormatError, match=r"calib.json: not valid JSON"):
        read_calib(bad)
    with pytest.raises(FormatError, match="file does not exist"):
        read_calib(tmp_path / "nope.json")


def test_missing_frame_is_named_when_needed(calib_doc, tmp_path):
    _, doc = calib_doc
    for cam in ("C1", "C2"):
        del doc["cameras"][cam]["P"]["W"]
    path = tmp_path / "calib.json"
    path.write_text(json.dumps(doc))
    calib = read_calib(path)
    assert calib.frames == ("N", "S")
    with pytest.raises(FormatError, match="no camera matrices for frame 'W'"):
        calib.camera_pair("W")
