"""Grasp parameters: Table I defaults, TOML loading, refusal of bad keys and values."""

import dataclasses

import pytest

from grasp.params import GraspParams, load_grasp_params
from recon.errors import FormatError, InputError


def test_defaults_are_table_one():
    assert dataclasses.asdict(GraspParams()) == {
        "gamma_deg": 30.0,
        "l_grasp_um": 200.0,
        "d_p_um": 100.0,
        "d_s_um": 350.0,
        "d_e_um": 100.0,
        "d_a_um": 500.0,
        "margin": "auto",
        "margin_k": 3.0,
        "margin_um": 0.0,
        "turn": "eq9",
        "jaw_tolerance_deg": 90.0,
        "objective": "distance",
        "align_resolution_deg": 1.0,
        "straightness_deg": 90.0,
    }


def test_load_from_toml_overrides_given_keys_only(tmp_path):
    path = tmp_path / "config.toml"
    path.write_text("[grasp]\nd_a_um = 400\ngamma_deg = 25.5\n[other]\nx = 1\n", encoding="utf-8")
    params = load_grasp_params(path)
    assert params == GraspParams(d_a_um=400.0, gamma_deg=25.5)
    assert isinstance(params.d_a_um, float)
    assert load_grasp_params(None) == GraspParams()


def test_misspelt_key_names_file_and_key(tmp_path):
    path = tmp_path / "config.toml"
    path.write_text("[grasp]\nd_a = 400\n", encoding="utf-8")
    with pytest.raises(FormatError, match="d_a") as info:
        load_grasp_params(path)
    assert info.value.path == path
    assert info.value.key == "d_a"


@pytest.mark.parametrize(("key", "value"), [("d_p_um", -1.0), ("gamma_deg", 91.0)])
def test_out_of_range_values_are_refused(key, value):
    with pytest.raises(InputError) as info:
        GraspParams(**{key: value})
    assert info.value.key == key
