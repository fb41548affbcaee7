"""Rig TOML config: the shipped example loads; misspelt keys and wrong types are refused."""

from __future__ import annotations

import pytest

from rig.config import load_rig_config
from rig.errors import RigConfigError
from rig.sim import SIMULATED_CONFIG


def test_simulated_config_loads():
    config = load_rig_config(SIMULATED_CONFIG)
    assert set(config.manipulators) == {"N", "S", "W"}
    assert [config.manipulators[n].x.channel for n in "NSW"] == [0, 3, 6]
    assert [config.manipulators[n].gripper.channel for n in "NSW"] == [9, 10, 11]
    assert config.rotary.channel == 12 and (config.xy_x.channel, config.xy_y.channel) == (13, 14)
    assert config.zoom.calibrated_zoom == 2.0
    assert config.navitar is not None and config.navitar.baudrate == 38400
    assert config.manipulators["S"].common_from_sensor[0] == (-1.0, 0.0, 0.0, 6000.0)


def test_misspelt_key_is_refused(tmp_path):
    path = _write_replace(tmp_path, "speed_um_s = 4000.0", "sped_um_s = 4000.0")
    with pytest.raises(RigConfigError, match=r"key 'xy_x\.sped_um_s': unknown key") as info:
        load_rig_config(path)
    assert "rig.toml" in str(info.value)


def _write_replace(tmp_path, old: str, new: str):
    path = tmp_path / "rig.toml"
    path.write_text(SIMULATED_CONFIG.read_text().replace(old, new, 1))
    return path


def test_wrong_type_and_missing_key_are_refused(tmp_path):
    with pytest.raises(RigConfigError, match=r"keep_alive_ms.*expected int"):
        load_rig_config(_write_replace(tmp_path, "keep_alive_ms = 0", 'keep_alive_ms = "0"'))
    with pytest.raises(RigConfigError, match=r"rotary\.channel.*missing"):
        load_rig_config(_write_replace(tmp_path, "channel = 12\n", ""))
    with pytest.raises(RigConfigError, match="not valid TOML"):
        load_rig_config(_write_replace(tmp_path, "[mcs]", "[mcs"))
    with pytest.raises(RigConfigError, match="does not exist"):
        load_rig_config(tmp_path / "missing.toml")


def test_values_are_checked(tmp_path):
    speed = "speed_um_s = 4000.0"
    cases = [
        (speed, speed + "\ndirection = 2", r"xy_x\.direction"),
        (speed, "speed_um_s = 0.0", r"'xy_x': speed 0\.0"),
        ("min_um = 1000.0", "min_um = 11000.0", r"'xy_x': soft limits"),
        ("[1.0, 0.0, 0.0, -6000.0]", "[2.0, 0.0, 0.0, -6000.0]", "rotation"),
        ("[0.0, 0.0, 1.0, -6000.0]]", "[0.0, 0.0, -1.0, -6000.0]]", "not a reflection"),
        ("channel = 14", "channel = 13", "channels used twice"),
    ]
    for old, new, message in cases:
        with pytest.raises(RigConfigError, match=message):
            load_rig_config(_write_replace(tmp_path, old, new))


@pytest.mark.parametrize(
    ("old", "new", "key"),
    [
        ("min_um = 1000.0", "min_um = -inf", r"key 'xy_x\.min_um': expected a finite number"),
        ("max_um = 11000.0", "max_um = inf", r"key 'xy_x\.max_um': expected a finite number"),
        ("speed_um_s = 4000.0", "speed_um_s = nan", r"key 'xy_x\.speed_um_s'"),
        ("max_rad = 3.3", "max_rad = inf", r"key 'rotary\.max_rad'"),
    ],
)
def test_infinite_or_nan_values_are_refused(tmp_path, old, new, key):
    with pytest.raises(RigConfigError, match=key):
        load_rig_config(_write_replace(tmp_path, old, new))


def test_channels_outside_the_controller_are_refused(tmp_path):
    with pytest.raises(RigConfigError, match=r"key 'xy_y\.channel': channel 15 outside .*0\.\.14"):
        load_rig_config(_write_replace(tmp_path, "channel = 14", "channel = 15"))
    with pytest.raises(RigConfigError, match=r"key 'rotary\.channel': channel -1"):
        load_rig_config(_write_replace(tmp_path, "channel = 12", "channel = -1"))
    with pytest.raises(RigConfigError, match=r"key 'xy_x\.channel': channel 13 outside .*0\.\.10"):
        load_rig_config(_write_replace(tmp_path, "channels = 15", "channels = 11"))
