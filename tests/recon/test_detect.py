"""The detection pipeline core (detect_bond) and its config, on rendered synthetic bonds."""

import numpy as np
import pytest

from recon.detect import detect_bond
from recon.errors import FormatError, InputError
from recon.io.calib import read_calib
from recon.io.images import read_image
from recon.io.truth import read_truth
from recon.params import (
    CorrespondConfig,
    DetectConfig,
    PreprocessConfig,
    detect_config_from_mapping,
    detect_params,
    load_detect_config,
)
from workbench.synth.dataset import synth_dataset


@pytest.fixture(scope="module")
def bond(tmp_path_factory):
    out = tmp_path_factory.mktemp("ds") / "ds"
    synth_dataset(out, n=1, seed=2, scale=0.5, cases=("legal",))
    calib = read_calib(out / "calib.json")
    images = [read_image(out / "b0001" / f"{c}.png", size=calib.image_size) for c in ("c1", "c2")]
    return images, calib, read_truth(out / "b0001" / "truth.json")


@pytest.mark.parametrize("matcher", ["epipolar", "curvature"])
def test_a_legal_bond_is_reconstructed(bond, matcher):
    (c1, c2), calib, truth = bond
    config = DetectConfig(correspond=CorrespondConfig(matcher=matcher))
    got = detect_bond(c1, c2, calib, config, PreprocessConfig())
    assert got.legal and got.reason is None and got.fibers is not None
    assert len(got.views) == 2 and got.pairing is not None and got.correspondences is not None
    assert got.timing_s["total"] >= got.timing_s["preprocess"] > 0
    error = np.linalg.norm(got.fibers.bond_point_um - truth.bond_point_um)
    true = np.concatenate([f.centerline_um for f in truth.fibers.values()])
    near = np.min(np.linalg.norm(got.fibers.fiber_a_um[::5, None] - true[None, ::2], axis=2), 1)
    if matcher == "epipolar":
        assert error < 20.0 and np.median(near) < 6.0
    else:  # the paper's matcher: z errs by the arc-length mismatch between its anchors
        assert np.median(near) < 60.0


def test_the_other_frames_give_the_same_bond(bond):
    (c1, c2), calib, _ = bond
    base = detect_bond(c1, c2, calib, DetectConfig(), PreprocessConfig())
    other = detect_bond(c1, c2, calib, DetectConfig(frame="W"), PreprocessConfig())
    assert base.fibers is not None and other.fibers is not None and other.frame == "W"

    # Fibre lengths do not depend on the frame (a rigid motion).
    def length(f):
        return np.sum(np.linalg.norm(np.diff(f, axis=0), axis=1))

    assert length(other.fibers.fiber_a_um) == pytest.approx(length(base.fibers.fiber_a_um),
                                                            rel=0.01)  # fmt: skip


def test_images_of_the_wrong_size_are_refused(bond):
    (c1, _), calib, _ = bond
    with pytest.raises(InputError, match="C2 image is 100x50"):
        detect_bond(c1, np.zeros((50, 100), np.uint8), calib, DetectConfig(), PreprocessConfig())


def test_a_dark_pair_has_no_object(bond):
    (c1, _), calib, _ = bond
    dark = np.zeros_like(c1)
    got = detect_bond(dark, dark, calib, DetectConfig(), PreprocessConfig())
    assert not got.legal and got.reason == "no-object" and got.fibers is None
    assert len(got.views) == 1  # stops at the first failing view


def test_config_keys_go_to_their_stage_and_typos_are_refused(tmp_path):
    got = detect_config_from_mapping(
        {"matcher": "curvature", "smooth_z_um": 35, "pairing_max_ratio": 0.4, "frame": "S"},
        source=None,
    )
    assert got.correspond.matcher == "curvature" and got.reconstruct.smooth_z_um == 35.0
    assert got.pairing.pairing_max_ratio == 0.4 and got.frame == "S"
    with pytest.raises(FormatError, match="unknown key") as info:
        detect_config_from_mapping({"smoth_z_um": 1.0}, source=None)
    assert info.value.key == "smoth_z_um"
    with pytest.raises(FormatError) as info:
        detect_config_from_mapping({"matcher": "sift"}, source=None)
    assert info.value.key == "matcher"
    path = tmp_path / "c.toml"
    path.write_text("[detect]\nframe = 'Q'\n")
    with pytest.raises(FormatError, match="c.toml"):
        load_detect_config(path)
    path.write_text("[detect]\nk_um = 40.0\n")
    assert load_detect_config(path).correspond.k_um == 40.0


def test_params_hold_table_one_names_and_the_stereo_parameters():
    params = detect_params(DetectConfig(), PreprocessConfig())
    assert params["T"] == "auto" and params["D_px"] == 100 and params["W_um"] == 50.0
    assert params["background"] == "grid" and params["k_sigma"] == 5.0
    assert params["matcher"] == "epipolar" and params["spacing_um"] == 5.0
    assert params["theta_deg"] == 4.0 and params["k_um"] == 30.0
