"""The pycolmap path against `pycolmap.synthesize_dataset` ground truth: a rig of two cameras
over 12 frames (the sweep's shape), fixed seeds, one thread, explicit tolerances.

Our views are built from COLMAP's own cameras and poses (pixel centres moved from index + 0.5
to the index), the tracks triangulated by `robust_tracks`, put into a Reconstruction by
`to_reconstruction` (which rebuilds the rig and the frames from the matrices alone) and refined
by `refine_points`."""

import numpy as np
import pytest

from recon.multiview.colmap import refine_points, to_reconstruction
from recon.multiview.triangulate import robust_tracks
from recon.multiview.views import SweepView

pycolmap = pytest.importorskip("pycolmap")

SIZE = (1024, 768)
TO_INDEX = np.array([[1.0, 0.0, -0.5], [0.0, 1.0, -0.5], [0.0, 0.0, 1.0]])


def _synthetic(seed: int, noise_px: float):
    """Ground truth and (noisy) copy of a 1-rig, 2-camera, 12-frame, 80-point scene."""
    pycolmap.set_random_seed(seed)
    options = pycolmap.SyntheticDatasetOptions(
        num_rigs=1,
        num_cameras_per_rig=2,
        num_frames_per_rig=12,
        num_points3D=80,
        camera_model_id=pycolmap.CameraModelId.PINHOLE,
        camera_params=[1280.0, 1280.0, 512.0, 384.0],
        camera_width=SIZE[0],
        camera_height=SIZE[1],
        num_points2D_without_point3D=0,
    )
    truth = pycolmap.synthesize_dataset(options)
    noisy = pycolmap.Reconstruction(truth)
    if noise_px > 0:
        pycolmap.synthesize_noise(pycolmap.SyntheticNoiseOptions(point2D_stddev=noise_px), noisy)
    return truth, noisy


def _views_and_tracks(rec):
    """Our SweepViews (C1 = the rig's reference camera) and (V, n, 2) index-convention obs."""
    ref = rec.rig(1).ref_sensor_id.id
    names = {ref: "C1", next(c for c in rec.cameras if c != ref): "C2"}
    order = []  # gt image ids in our view order: frame by frame, C1 then C2
    for k, frame_id in enumerate(sorted(rec.frames)):
        members = [i for i in rec.images if rec.image(i).frame_id == frame_id]
        members.sort(key=lambda i: names[rec.image(i).camera_id])
        order += [(k, i) for i in members]
    views = []
    for k, i in order:
        image = rec.image(i)
        P = TO_INDEX @ rec.camera(image.camera_id).calibration_matrix()
        # the frame index stands in for the stage angle: it only keys the frame
        views.append(
            SweepView(names[image.camera_id], float(k), P @ image.cam_from_world().matrix())
        )
    row = {i: v for v, (_, i) in enumerate(order)}
    ids = sorted(rec.point3D_ids())
    obs = np.full((len(views), len(ids), 2), np.nan)
    for j, pid in enumerate(ids):
        for element in rec.point3D(pid).track.elements:
            xy = rec.image(element.image_id).points2D[element.point2D_idx].xy
            obs[row[element.image_id], j] = np.asarray(xy) - 0.5
    return views, obs, [i for _, i in order], ids


def _run(noisy):
    views, obs, order, ids = _views_and_tracks(noisy)
    Ps = np.stack([v.P for v in views])
    linear, _, kept = robust_tracks(Ps, obs, np.zeros((obs.shape[1], 3)), max_residual_px=5.0)
    rec = to_reconstruction(tuple(views), SIZE, linear, kept)
    return views, order, ids, linear, rec, refine_points(rec, num_threads=1)


def test_the_rig_and_frames_rebuilt_from_matrices_are_colmaps_own():
    truth, _ = _synthetic(seed=5, noise_px=0.0)
    _, order, _, _, rec, _ = _run(truth)
    assert (rec.num_rigs(), rec.num_frames(), rec.num_images()) == (1, 12, 24)
    for ours, gt_id in enumerate(order, start=1):
        np.testing.assert_allclose(
            rec.image(ours).cam_from_world().matrix(),
            truth.image(gt_id).cam_from_world().matrix(),
            atol=1e-9,
        )
    c2 = pycolmap.sensor_t(type=pycolmap.SensorType.CAMERA, id=2)
    np.testing.assert_allclose(
        rec.rig(1).sensor_from_rig(c2).matrix(),
        truth.rig(1).sensor_from_rig(c2).matrix(),
        atol=1e-12,
    )


def test_exact_observations_triangulate_and_refine_onto_the_truth():
    truth, _ = _synthetic(seed=5, noise_px=0.0)
    _, _, ids, linear, rec, refined = _run(truth)
    true_xyz = np.array([truth.point3D(i).xyz for i in ids])
    np.testing.assert_allclose(linear, true_xyz, atol=1e-9)
    np.testing.assert_allclose(refined, true_xyz, atol=1e-9)
    assert rec.compute_mean_reprojection_error() < 1e-6


@pytest.mark.parametrize("seed", [5, 17])
def test_noisy_observations_refine_to_within_the_noise(seed):
    truth, noisy = _synthetic(seed=seed, noise_px=0.5)
    _, _, ids, linear, rec, refined = _run(noisy)
    true_xyz = np.array([truth.point3D(i).xyz for i in ids])
    err_linear = np.linalg.norm(linear - true_xyz, axis=1)
    err_refined = np.linalg.norm(refined - true_xyz, axis=1)
    # 0.5 px at f = 1280 and ~5 units away is ~0.002 units per view; 24 views average it
    assert np.median(err_refined) < 1.5e-3  # measured 7.2e-4 (seeds 5 and 17)
    assert np.median(err_refined) <= np.median(err_linear) * 1.05  # BA does not make it worse
    # the mean of a 2D normal's length is sigma sqrt(pi / 2) = 0.63 px, less the 3 of 48
    # degrees of freedom a point takes up: about 0.61 px (measured 0.61, 0.62)
    assert 0.55 < rec.compute_mean_reprojection_error() < 0.66
    again = _run(noisy)[5]
    np.testing.assert_array_equal(again, refined)  # one thread: bit-for-bit reproducible
