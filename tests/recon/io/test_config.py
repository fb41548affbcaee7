"""Stage configs from TOML and flags: typed, and a misspelt key is an error."""

from dataclasses import dataclass
from typing import Literal

import pytest

from recon.errors import FormatError
from recon.io.config import check_toml_tables, config_from_toml, config_to_dict, with_overrides


@dataclass(frozen=True)
class _Config:
    d_a_um: float = 500.0
    levels: int = 3
    variant: Literal["paper", "every-level"] = "paper"
    margin_dn: int | None = None


def test_toml_values_override_defaults_and_ints_become_floats(tmp_path):
    path = tmp_path / "cfg.toml"
    path.write_text('[grasp]\nd_a_um = 450\nvariant = "every-level"\n')
    config = config_from_toml(_Config, path, section="grasp")
    assert config == _Config(d_a_um=450.0, variant="every-level")
    assert isinstance(config.d_a_um, float)
    assert config_to_dict(config)["levels"] == 3


def test_misspelt_key_and_wrong_type_are_errors(tmp_path):
    path = tmp_path / "cfg.toml"
    path.write_text("[grasp]\nd_a = 450\n")
    with pytest.raises(FormatError, match=r"cfg.toml: key 'd_a': unknown key"):
        config_from_toml(_Config, path, section="grasp")
    path.write_text('[grasp]\nlevels = "three"\n')
    with pytest.raises(FormatError, match=r"key 'levels': expected int"):
        config_from_toml(_Config, path, section="grasp")
    path.write_text('[grasp]\nvariant = "bisect"\n')
    with pytest.raises(FormatError, match="expected 'paper' or 'every-level'"):
        config_from_toml(_Config, path, section="grasp")


def test_flags_override_and_none_means_not_given():
    config = with_overrides(_Config(), {"d_a_um": 300.0, "levels": None, "margin_dn": 4})
    assert config == _Config(d_a_um=300.0, margin_dn=4)


def test_missing_section_gives_defaults_and_bad_toml_is_named(tmp_path):
    path = tmp_path / "cfg.toml"
    path.write_text("[other]\nx = 1\n")
    assert config_from_toml(_Config, path, section="grasp") == _Config()
    path.write_text("[grasp\n")
    with pytest.raises(FormatError, match="cfg.toml: not valid TOML"):
        config_from_toml(_Config, path, section="grasp")


def test_unknown_table_and_unreadable_file_are_named(tmp_path):
    path = tmp_path / "cfg.toml"
    path.write_text("[grsp]\nd_a_um = 3000\n")
    with pytest.raises(FormatError, match=r"cfg.toml: key 'grsp': unknown table; expected one of"):
        check_toml_tables(path, ("grasp", "detect"))
    with pytest.raises(FormatError, match=r"cannot be read"):
        config_from_toml(_Config, tmp_path, section="grasp")  # a folder, not a file
