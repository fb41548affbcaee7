"""The run's planning from a ``[run]`` table and flags: what each asks for, bad input named."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from grasp.params import GraspParams
from recon.errors import FormatError, InputError
from workbench.cli.run import add_planning_arguments, planning_params, run_config
from workbench.run import RunConfig
from workbench.simrig.contact import ContactParams
from workbench.simrig.session import SimSettings


def _args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_planning_arguments(parser)
    return parser.parse_args(list(argv))


def test_without_a_file_the_rig_planning_takes_the_simulated_grippers_tolerance():
    params = planning_params(_args(), SimSettings())
    assert (params.turn, params.objective) == ("least-squares", "alignment")
    assert params.jaw_tolerance_deg == pytest.approx(35.0 * (0.01 / 0.15) ** 0.5)
    assert params.align_resolution_deg == 1.0 and params.straightness_deg == 3.0
    # Table I and the margin are the paper's: the rig planning adds, it does not relax.
    assert params.gamma_deg == 30.0 and params.d_a_um == 500.0 and params.margin == "auto"
    # A stiffer-slipping gripper (slip_misalign 0.6): half the tolerance, from the same rule.
    stiff = SimSettings(contact=ContactParams(slip_misalign=0.6))
    assert planning_params(_args(), stiff).jaw_tolerance_deg == pytest.approx(
        params.jaw_tolerance_deg / 2
    )


def test_the_run_table_sets_the_tolerance_and_a_flag_overrides_it(tmp_path):
    path = tmp_path / "run.toml"
    path.write_text(
        "[run]\njaw_tolerance_deg = 12\nalign_resolution_deg = 0.5\n[grasp]\nd_a_um = 400\n",
        encoding="utf-8",
    )
    params = planning_params(_args("--config", str(path)), SimSettings())
    assert (params.jaw_tolerance_deg, params.align_resolution_deg, params.d_a_um) == (
        12.0,
        0.5,
        400.0,
    )
    flagged = planning_params(
        _args("--config", str(path), "--jaw-tolerance-deg", "7"), SimSettings()
    )
    assert flagged.jaw_tolerance_deg == 7.0 and flagged.d_a_um == 400.0
    # The paper's planning from the file is [grasp] as it is.
    path.write_text('[run]\nplanning = "paper"\n[grasp]\nd_a_um = 400\n', encoding="utf-8")
    assert planning_params(_args("--config", str(path)), SimSettings()) == GraspParams(d_a_um=400.0)


@pytest.mark.parametrize(
    ("text", "key", "expected"),
    [
        ("[run]\njaw_tolerance_deg = 120\n", "jaw_tolerance_deg", "expected 0 to 90 degrees"),
        ("[run]\njaw_tolerance = 9\n", "jaw_tolerance", "unknown key"),
        ('[run]\nplanning = "best"\n', "planning", "expected 'rig' or 'paper'"),
        ('[run]\nplanning = "paper"\njaw_tolerance_deg = 9\n', "jaw_tolerance_deg", "paper's"),
        ("[runs]\njaw_tolerance_deg = 9\n", "runs", "unknown table"),
        ("[run]\nregrip_attempts = -1\n", "regrip_attempts", "expected an integer 0 to 5"),
        ("[run]\nregrip_attempts = 1.5\n", "regrip_attempts", "expected int"),
    ],
)
def test_a_bad_run_table_names_the_file_and_the_key(tmp_path, text, key, expected):
    path = tmp_path / "run.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(FormatError, match=expected) as info:
        planning_params(_args("--config", str(path)), SimSettings())
    assert info.value.path == path and info.value.key == key
    assert "run.toml" in str(info.value)


def test_one_regrip_by_default_the_file_and_the_flag_set_it(tmp_path):
    assert run_config(_args()).regrip_attempts == 1
    path = tmp_path / "run.toml"
    path.write_text("[run]\nregrip_attempts = 0\n", encoding="utf-8")
    assert run_config(_args("--config", str(path))).regrip_attempts == 0
    assert run_config(_args("--config", str(path), "--regrip-attempts", "2")).regrip_attempts == 2
    with pytest.raises(InputError, match="regrip_attempts"):
        run_config(_args("--regrip-attempts", "9"))


def test_a_flag_for_the_paper_with_a_tolerance_is_refused():
    with pytest.raises(InputError, match="paper's planning has no jaw tolerance"):
        planning_params(_args("--planning", "paper", "--jaw-tolerance-deg", "9"), SimSettings())
    assert RunConfig().grasp_params(9.0).jaw_tolerance_deg == 9.0


def test_the_turn_made_stays_within_half_a_turn_either_way():
    from grasp.align import jaw_misalign_rad
    from workbench.run import stage_turn_rad

    # Eq. (9) turns by -179 degrees; the secondary lies 12 degrees off after it, so the
    # least-squares correction is -4 degrees: -183, made as +177 (the stage ends at ±3.3 rad).
    alpha = np.deg2rad(-179.0)
    sections = np.deg2rad([90.0, 90.0, 12.0]) - alpha
    turn = stage_turn_rad("least-squares", alpha, sections)
    assert np.rad2deg(turn) == pytest.approx(177.0)
    np.testing.assert_allclose(np.rad2deg(jaw_misalign_rad(sections, turn)), [4.0, 4.0, 8.0])
    assert stage_turn_rad("eq9", alpha, sections) == pytest.approx(alpha)
    assert np.rad2deg(stage_turn_rad("aligned", alpha, sections)) == pytest.approx(175.0)
