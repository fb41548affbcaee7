"""``fiberbond detect`` with its grasp step: plans in result.json, checked on the truth."""

import numpy as np
import pytest

from grasp.align import rotation_z
from grasp.params import GraspParams
from grasp.validate import check_on_truth
from recon.io.result import read_result
from recon.io.truth import read_truth
from recon.polyline import match_to_truth, polyline_distance_um
from workbench.cli import main
from workbench.synth.dataset import synth_dataset, synth_rig


@pytest.fixture(scope="module")
def bond(tmp_path_factory):
    """One half-size legal bond (seed 0) that Table I can grasp."""
    out = tmp_path_factory.mktemp("ds") / "ds"
    synth_dataset(out, n=1, seed=0, scale=0.5, cases=("legal",))
    return out


def _detect(bond, out, *extra):
    images = [bond / "b0001" / "c1.png", bond / "b0001" / "c2.png"]
    return main(
        [
            "detect",
            *map(str, images),
            "--calib",
            str(bond / "calib.json"),
            "--out",
            str(out),
            *map(str, extra),
        ]
    )


def test_detect_writes_a_grasp_plan_that_holds_on_the_truth(bond, tmp_path, capsys):
    out = tmp_path / "result.json"
    assert _detect(bond, out) == 0
    assert capsys.readouterr().out.splitlines() == [f"wrote {out}: legal, graspable"]
    result = read_result(out)
    assert result.legal and result.graspable and result.reason is None
    assert result.grasp is not None and result.alpha_rad is not None
    assert set(result.grasp["targets"]) == {"N", "S", "W"}
    assert result.params["d_a_um"] == 500.0 and result.params["T"] == "auto"
    assert result.timing_s["grasp"] > 0.0
    assert result.timing_s["total"] >= result.timing_s["grasp"]
    truth = read_truth(bond / "b0001" / "truth.json")
    true = {n: truth.fibers[n].centerline_um for n in ("A", "B")}
    assert result.fibers_um is not None
    claimed = match_to_truth(result.fibers_um, true).names[result.grasp["primary_fiber"]]
    check = check_on_truth(
        result.grasp["primary"],
        result.grasp["secondary"],
        claimed,
        true,
        truth.bond_point_um,
        GraspParams(),
    )
    assert check.valid, check
    assert np.all(check.on_fiber_um < 11.0)  # measured 0.5, 4.0 and 5.3 µm


def test_grasp_table_of_the_config_and_no_grasp(bond, tmp_path, capsys):
    config = tmp_path / "config.toml"
    config.write_text("[grasp]\nd_a_um = 3000\n", encoding="utf-8")
    out = tmp_path / "strict.json"
    assert _detect(bond, out, "--config", config) == 0
    printed = capsys.readouterr().out.splitlines()
    assert printed == [f"wrote {out}: legal, ungraspable (no-primary-points)"]
    strict = read_result(out)
    assert strict.legal and not strict.graspable and strict.reason == "no-primary-points"
    assert strict.grasp is None and strict.params["d_a_um"] == 3000.0
    skipped = tmp_path / "skipped.json"
    assert _detect(bond, skipped, "--no-grasp") == 0
    plain = read_result(skipped)
    assert plain.legal and plain.grasp is None and "d_a_um" not in plain.params
    assert plain.graspable is None and plain.reason is None  # not planned, not ungraspable


def test_a_misspelt_grasp_key_is_an_error_naming_it(bond, tmp_path, capsys):
    config = tmp_path / "config.toml"
    config.write_text("[grasp]\nd_a = 400\n", encoding="utf-8")
    assert _detect(bond, tmp_path / "r.json", "--config", config) == 1
    err = capsys.readouterr().err
    assert "d_a" in err and "config.toml" in err
    assert not (tmp_path / "r.json").exists()


def test_the_stage_move_of_the_result_puts_each_jaw_on_its_true_fibre(bond, tmp_path):
    """Executed from result.json alone on the true bond: shift, turn, then the targets."""
    out = tmp_path / "result.json"
    assert _detect(bond, out) == 0
    result = read_result(out)
    assert result.grasp is not None and result.stage_move is not None
    rig = synth_rig(0, scale=0.5)
    truth = read_truth(bond / "b0001" / "truth.json")
    true = {n: truth.fibers[n].centerline_um for n in ("A", "B")}
    assert result.fibers_um is not None
    primary = match_to_truth(result.fibers_um, true).names[result.grasp["primary_fiber"]]
    secondary = "B" if primary == "A" else "A"
    # The rig's own motion, not the planner's model: the xy stage carries the sample by
    # (dx, dy, 0) of frame N, then the rotary stage turns it about the stage frame's z.
    shift_n = np.r_[result.stage_move["xy_shift_um"], 0.0]
    shift_stage = rig.to_stage("N", shift_n[None]) - rig.to_stage("N", np.zeros((1, 3)))
    turn = rotation_z(result.stage_move["alpha_rad"])

    def moved(points_n: np.ndarray) -> np.ndarray:
        return (rig.to_stage("N", points_n) + shift_stage) @ turn.T

    points = {"N": result.grasp["primary"][0], "S": result.grasp["primary"][1],
              "W": result.grasp["secondary"]}  # fmt: skip
    for frame, fibre in (("N", primary), ("S", primary), ("W", secondary)):
        reconstruction_err = polyline_distance_um(points[frame], true[fibre])[0]
        jaw = result.grasp["targets"][frame] + rig.tool_offsets_um[frame]
        on_fibre = polyline_distance_um(jaw, rig.to_frame(frame, moved(true[fibre])))[0]
        assert on_fibre <= 2.0 + reconstruction_err, (frame, on_fibre, reconstruction_err)
    # after_turn is the move applied to the planned points, in the result's frame.
    after = moved(np.vstack([result.grasp["primary"], result.grasp["secondary"]]))
    np.testing.assert_allclose(result.grasp["after_turn"]["primary"], rig.to_frame("N", after[:2]),
                               atol=1e-6)  # fmt: skip
