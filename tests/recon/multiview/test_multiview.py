"""Multi-view geometry on hand-built cameras: stage turns, DLT decomposition, many-view
triangulation with outliers, and the pycolmap Reconstruction with its rig, read back."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from recon.camera import project
from recon.multiview.colmap import decompose, refine_points, to_reconstruction
from recon.multiview.triangulate import robust_tracks, triangulate_tracks
from recon.multiview.views import SweepView, turn_matrix

SIZE = (2452, 2056)


def _camera(tilt_deg: float, skew: float = 0.0) -> np.ndarray:
    """A microscope-like camera 100 mm above the origin, tilted about x (K with a skew)."""
    K = np.array([[40000.0, skew, 1226.0], [0.0, 40100.0, 1028.0], [0.0, 0.0, 1.0]])
    R = Rotation.from_euler("x", 180 + tilt_deg, degrees=True).as_matrix()
    centre = np.array([0.0, -1e5 * np.sin(np.radians(tilt_deg)), 1e5])
    return K @ np.c_[R, -R @ centre]


AXIS_POINT = np.array([30.0, -20.0, 0.0])
AXIS_DIR = np.array([0.01, 0.0, 1.0])  # nearly parallel to the optical axes, as on the rig


def _views(angles):
    axis_point, axis_dir = AXIS_POINT, AXIS_DIR
    P = {"C1": _camera(-4.0, skew=3.0), "C2": _camera(4.0)}
    return [
        SweepView(cam, float(a), P[cam] @ turn_matrix(float(a), axis_point, axis_dir))
        for a in angles
        for cam in ("C1", "C2")
    ]


def test_a_turn_keeps_the_axis_and_turns_counter_clockwise_seen_from_above():
    point = np.array([10.0, 5.0, 0.0])
    T = turn_matrix(np.pi / 2, point, np.array([0.0, 0.0, 1.0]))
    np.testing.assert_allclose(T @ np.r_[point, 1], np.r_[point, 1], atol=1e-12)
    np.testing.assert_allclose(
        T @ np.r_[point + np.array([1, 0, 0]), 1], np.r_[point + np.array([0, 1, 0]), 1], atol=1e-12
    )


def test_decompose_gives_back_the_matrix_with_a_rotation():
    P = 3.7 * _camera(4.0, skew=5.0)
    K, R, t = decompose(P)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    rebuilt = K @ np.c_[R, t]
    np.testing.assert_allclose(rebuilt / rebuilt[2, 3], P / P[2, 3], rtol=1e-9)
    assert K[0, 1] == pytest.approx(5.0, rel=1e-6) and K[0, 0] > 0 and K[1, 1] > 0


def _scene(rng, n=60, noise_px=0.2):
    views = _views(np.linspace(0, 2 * np.pi, 12, endpoint=False))
    points = rng.uniform(-600, 600, (n, 3)) * [1, 1, 0.05]
    Ps = np.stack([v.P for v in views])
    obs = np.stack([project(P, points) for P in Ps]) + rng.normal(0, noise_px, (len(Ps), n, 2))
    return views, Ps, points, obs


def test_many_views_triangulate_closer_than_a_pair_and_outliers_are_dropped():
    rng = np.random.default_rng(7)
    _, Ps, points, obs = _scene(rng)
    hint = points + rng.normal(0, 30, points.shape)
    pair, _, _ = triangulate_tracks(Ps[:2], obs[:2], hint)
    many, rms, views = triangulate_tracks(Ps, obs, hint)
    err_pair = np.median(np.linalg.norm(pair - points, axis=1))
    err_many = np.median(np.linalg.norm(many - points, axis=1))
    assert err_many < 0.5 * err_pair
    assert np.all(views == 24) and np.median(rms) == pytest.approx(
        0.2 * np.sqrt(2) / np.sqrt(2), rel=0.5
    )
    corrupted = obs.copy()
    corrupted[5, :, 0] += 25.0  # one view 25 px off
    corrupted[:, :3] = np.nan  # three tracks nobody saw
    corrupted[:22, 3] = np.nan  # one track seen twice only
    robust, rms, kept = robust_tracks(Ps, corrupted, hint)
    assert np.isnan(robust[:4]).all()
    assert np.isnan(kept[5, 4:]).all()  # the bad view was dropped from every track
    assert np.median(np.linalg.norm(robust[4:] - points[4:], axis=1)) < 1.5 * err_many


def test_the_pycolmap_reconstruction_holds_the_rig_refines_points_and_reads_back(tmp_path):
    pycolmap = pytest.importorskip("pycolmap")
    rng = np.random.default_rng(11)
    views, _, points, obs = _scene(rng, noise_px=0.0)
    start = points + rng.normal(0, 3.0, points.shape)
    rec = to_reconstruction(tuple(views), SIZE, start, obs)
    assert (rec.num_frames(), rec.num_images(), rec.num_points3D()) == (12, 24, 60)
    refined = refine_points(rec)
    np.testing.assert_allclose(refined, points, atol=1e-3)  # exact pixels: back on the truth
    assert rec.compute_mean_reprojection_error() < 1e-3
    rec.write(str(tmp_path))
    again = pycolmap.Reconstruction(str(tmp_path))
    assert (again.num_frames(), again.num_images(), again.num_points3D()) == (12, 24, 60)
    # C1 (with skew) at the last angle sees the points where its DLT matrix says, skew mapped
    image = again.image(23)
    xy = np.array([p.xy for p in image.points2D]) - 0.5
    K, _, _ = decompose(views[0].P)
    K0 = np.array([[K[0, 0], 0, K[0, 2]], [0, K[1, 1], K[1, 2]], [0, 0, 1.0]])
    expected = project(K0 @ np.linalg.inv(K) @ views[-2].P, points)
    np.testing.assert_allclose(xy, expected, atol=1e-6)


def test_half_widths_and_the_junction_of_two_crossing_bars():
    from recon.multiview.occlusion import half_widths_px, in_junction

    binary = np.zeros((200, 300), dtype=bool)
    binary[95:106, 20:280] = True  # a bar 11 px wide along u
    binary[10:190, 145:166] = True  # one 21 px wide along v, crossing it
    a = np.c_[np.arange(20, 280), np.full(260, 100)].astype(float)
    b = np.c_[np.full(180, 155), np.arange(10, 190)].astype(float)
    np.testing.assert_allclose(half_widths_px(binary, (a, b)), [5.5, 10.5], atol=0.3)
    hidden = in_junction(a, b, reach_px=5.5 + 10.5)
    # a point of A is in the junction where B's centreline is nearer than the two half-widths
    np.testing.assert_array_equal(hidden, np.abs(a[:, 0] - 155) < 16)
    with_gaps = a.copy()
    with_gaps[::7] = np.nan
    assert not in_junction(with_gaps, b, reach_px=16)[::7].any()
