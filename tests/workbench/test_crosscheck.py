"""``fiberbond crosscheck`` on a rendered sweep with truth: the multi-view reconstruction, its
COLMAP model read back, and the stereo result flagged when its depth is wrong at the bond."""

import json

import numpy as np
import pytest

from recon.io.dataset import read_dataset
from recon.io.result import read_result, write_result
from workbench.cli import main
from workbench.synth.dataset import synth_dataset

pytestmark = pytest.mark.slow  # full resolution: at half size the pixel (5 µm) is too coarse


@pytest.fixture(scope="module")
def bond(tmp_path_factory):
    """One graspable legal bond with an 8-angle sweep, and its stereo result."""
    root = tmp_path_factory.mktemp("cc")
    synth_dataset(root / "ds", n=1, seed=0, cases=("legal",), sweep=8)
    assert main(["detect", "--dataset", str(root / "ds"), "--out", str(root / "detect")]) == 0
    entry = read_dataset(root / "ds" / "dataset.json").bonds[0]
    return root, entry.sweep, root / "detect" / f"{entry.id}.json"


@pytest.fixture(scope="module")
def checked(bond):
    root, sweep, stereo = bond
    out = root / "cc"
    assert main(["crosscheck", str(sweep), "--stereo", str(stereo), "--out", str(out)]) == 0
    return out, json.loads((out / "crosscheck.json").read_text())


def test_synth_lists_the_sweep_and_its_angles(bond):
    _, sweep, _ = bond
    doc = json.loads(sweep.read_text())
    assert doc["format"] == "fiberbond-sweep/1"
    np.testing.assert_allclose(doc["angles_rad"], 2 * np.pi * np.arange(8) / 8)
    assert len(doc["images"]["C1"]) == len(doc["images"]["C2"]) == 8


def test_the_multiview_result_is_close_to_the_truth_and_reads_as_a_detection(checked):
    out, doc = checked
    result = read_result(out / "multiview.json")
    assert result.legal and result.graspable is None and result.grasp is None
    assert doc["multiview_vs_truth_median_um"] < 2.0
    # Both from sub-pixel centrelines (recon.centreline): the sweep's views must beat the pair's.
    assert doc["multiview_vs_truth_median_um"] < doc["stereo_vs_truth_median_um"], doc
    assert doc["stereo_vs_multiview_mean_um"] < 8.0  # measured 4.3 µm
    assert doc["suspect"] is False


def test_the_colmap_model_and_the_point_cloud_read_back(checked):
    pycolmap = pytest.importorskip("pycolmap")
    import open3d as o3d

    out, _ = checked
    rec = pycolmap.Reconstruction(str(out / "colmap"))
    assert rec.num_images() == 16 and rec.num_frames() == 8 and rec.num_points3D() > 500
    assert rec.compute_mean_reprojection_error() < 1.0
    cloud = o3d.io.read_point_cloud(str(out / "points.ply"))
    assert len(cloud.points) == rec.num_points3D()


def test_a_stereo_result_30um_too_deep_at_the_bond_is_suspect(bond, checked, tmp_path):
    _, sweep, stereo_path = bond
    stereo = read_result(stereo_path)
    assert stereo.grasp is not None, "the fixture's bond must be graspable"
    centre = stereo.bond_point_um

    def deepen(points):
        points = np.array(points, dtype=float).reshape(-1, 3)
        bump = 30.0 * np.exp(-0.5 * (np.linalg.norm(points[:, :2] - centre[:2], axis=1) / 400) ** 2)
        points[:, 2] += bump
        return points

    grasp = dict(stereo.grasp)
    grasp["primary"] = deepen(grasp["primary"])
    grasp["secondary"] = deepen(grasp["secondary"])[0]
    corrupted = type(stereo)(
        **{**stereo.__dict__, "fibers_um": {k: deepen(v) for k, v in stereo.fibers_um.items()},
           "bond_point_um": deepen(centre)[0], "grasp": grasp}
    )  # fmt: skip
    write_result(tmp_path / "bad.json", corrupted)
    out = tmp_path / "cc"
    assert (
        main(["crosscheck", str(sweep), "--stereo", str(tmp_path / "bad.json"), "--out", str(out)])
        == 0
    )
    doc = json.loads((out / "crosscheck.json").read_text())
    assert doc["suspect"] is True
    assert doc["bond_point_disagreement_um"] > 15.0
    assert checked[1]["bond_point_disagreement_um"] < 15.0
    assert checked[1]["max_grasp_point_disagreement_um"] < 15.0


def test_study_crosscheck_puts_suspect_and_the_disagreement_in_the_table(bond, tmp_path):
    import pyarrow.parquet as pq

    root, _, _ = bond
    out = tmp_path / "study"
    assert (
        main(["study", str(root / "ds"), "--out", str(out), "--crosscheck", "--workers", "1"]) == 0
    )
    row = pq.read_table(out / "bonds.parquet").to_pylist()[0]
    doc = json.loads((out / "crosscheck" / row["id"] / "crosscheck.json").read_text())
    assert doc["stereo"] == f"results/{row['id']}.json"
    assert row["crosscheck_suspect"] is doc["suspect"] is False
    assert row["crosscheck_mean_um"] == doc["stereo_vs_multiview_mean_um"] < 8.0
    assert row["crosscheck_hausdorff_um"] == doc["stereo_vs_multiview_hausdorff_um"]
    assert row["crosscheck_grasp_point_um"] == doc["max_grasp_point_disagreement_um"] < 15.0
    assert row["crosscheck_bond_point_um"] == doc["bond_point_disagreement_um"]
    assert row["bond_height_multiview_um"] == doc["bond_height_multiview_um"]
    assert row["multiview_vs_truth_median_um"] == doc["multiview_vs_truth_median_um"] < 2.0
    assert row["crosscheck_error"] is None
    result = json.loads((out / "results" / f"{row['id']}.json").read_text())
    assert (
        "sweep" in result["provenance"]["inputs"]
        and "sweep_C2_07" in result["provenance"]["inputs"]
    )
    plain = tmp_path / "plain"
    assert main(["study", str(root / "ds"), "--out", str(plain), "--workers", "1"]) == 0
    row = pq.read_table(plain / "bonds.parquet").to_pylist()[0]
    assert row["crosscheck_suspect"] is None and not (plain / "crosscheck").exists()


def test_a_sweep_whose_reference_view_shows_no_bond_is_a_crosscheck_error(bond, tmp_path):
    import shutil

    import pyarrow.parquet as pq

    from recon.io.images import read_image, write_png

    root, sweep, _ = bond
    data = tmp_path / "ds"
    shutil.copytree(root / "ds", data)
    reference = data / sweep.relative_to(root / "ds").parent / "sweep" / "c1_00.png"
    image = read_image(reference)
    write_png(reference, np.full_like(image, int(np.median(image))))  # the background alone
    out = tmp_path / "study"
    assert main(["study", str(data), "--out", str(out), "--crosscheck", "--workers", "1"]) == 0
    row = pq.read_table(out / "bonds.parquet").to_pylist()[0]
    assert row["legal"] is True and row["error"] is None  # the stereo pair is untouched
    assert row["crosscheck_suspect"] is None
    assert "no multi-view reconstruction" in row["crosscheck_error"]
    assert "sweep.json" in row["crosscheck_error"]


def test_the_sift_path_triangulates_with_the_known_poses_and_says_how_it_did(bond, tmp_path):
    pycolmap = pytest.importorskip("pycolmap")
    _, sweep, stereo = bond
    out = tmp_path / "cc"
    argv = ["crosscheck", str(sweep), "--stereo", str(stereo), "--out", str(out), "--sift"]
    assert main(argv) == 0
    report = json.loads((out / "crosscheck.json").read_text())["sift"]
    rec = pycolmap.Reconstruction(str(out / "sift"))
    assert rec.num_images() == 16 and rec.num_frames() == 8
    assert rec.num_points3D() == report["points"] >= report["points_on_fibers"]
    assert report["keypoints_median"] > 0 and report["image_pairs"] == 16 * 15 // 2
    failed = report["points_on_fibers"] < 10 or report["coverage"] < 0.5
    assert report["failed"] is failed and (report["why"] is None) is (not failed)
    # SIFT finds the fibres' ends, the crossing and dust, not their length: measured 5 %
    assert report["coverage"] < 0.5 and report["failed"] is True
    # where it does find the fibres it agrees with the truth: poses, skew and pixel centres
    # of the second path are right (measured 0.3 µm)
    assert report["points_on_fibers"] >= 5 and report["median_to_truth_um"] < 2.0
