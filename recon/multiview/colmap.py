"""The pycolmap edge: the sweep as a COLMAP Reconstruction with its known rig, and bundle
adjustment of the track points with every pose and intrinsic held.

Each camera's DLT matrix is decomposed (RQ, signs fixed) into K [R | t]. PINHOLE has no skew,
so K0 is K without it and every observation is mapped by K0 K^-1 (exact, unlike dropping the
skew). The two cameras are one rig, C1 the reference sensor and C2 at its calibrated relative
pose; each stage angle is a frame whose rig_from_world is C1's pose of the turned bond. COLMAP
keypoints sit at array index + 0.5: observations and principal points are shifted by half a
pixel at this boundary and back.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from recon.multiview.views import SweepView

CAMERA_IDS = {"C1": 1, "C2": 2}
HALF_PIXEL = 0.5


def decompose(P: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """K (3, 3) upper triangular with a positive diagonal and K[2, 2] = 1, R (3, 3), t (3,).

    ``P`` equals K [R | t] up to scale, with det(R) = +1.
    """
    P = P * np.sign(np.linalg.det(P[:, :3]))
    K, R = scipy.linalg.rq(P[:, :3])
    signs = np.diag(np.sign(np.diag(K)))
    K, R = K @ signs, signs @ R
    return K / K[2, 2], R, np.linalg.solve(K, P[:, 3])


def to_reconstruction(
    views: tuple[SweepView, ...], size: tuple[int, int], points_um: np.ndarray, obs_px: np.ndarray
):
    """The pycolmap Reconstruction of the views, their rig and frames, and the tracks.

    Parameters
    ----------
    views : the V views (both cameras at every angle).
    size : (width, height) of the images.
    points_um : (n, 3) track points, in the views' frame.
    obs_px : (V, n, 2) their observations, NaN where a view does not see a point.
    """
    import pycolmap

    parts = {cam: decompose(next(v for v in views if v.camera == cam).P) for cam in CAMERA_IDS}
    skew_fix = observation_maps(views)
    rec = pycolmap.Reconstruction()
    for cam, (K, _, _) in parts.items():
        K0 = skew_fix[cam] @ K
        params = [K0[0, 0], K0[1, 1], K0[0, 2] + HALF_PIXEL, K0[1, 2] + HALF_PIXEL]
        camera = pycolmap.Camera(
            model="PINHOLE",
            width=size[0],
            height=size[1],
            params=params,
            camera_id=CAMERA_IDS[cam],
        )
        rec.add_camera(camera)
    sensors = {
        c: pycolmap.sensor_t(type=pycolmap.SensorType.CAMERA, id=i) for c, i in CAMERA_IDS.items()
    }
    rig = pycolmap.Rig(rig_id=1)
    rig.add_ref_sensor(sensors["C1"])
    (_, R1, t1), (_, R2, t2) = parts["C1"], parts["C2"]
    R21 = R2 @ R1.T
    rig.add_sensor(sensors["C2"], pycolmap.Rigid3d(pycolmap.Rotation3d(R21), t2 - R21 @ t1))
    rec.add_rig(rig)
    seen = ~np.isnan(obs_px[:, :, 0])
    image_of_view: dict[int, int] = {}
    angles = sorted({v.angle_rad for v in views})
    for k, angle in enumerate(angles):
        members = [i for i, v in enumerate(views) if v.angle_rad == angle]
        c1 = next(i for i in members if views[i].camera == "C1")
        _, R, t = decompose(views[c1].P)
        frame = pycolmap.Frame(
            frame_id=k + 1, rig_id=1, rig_from_world=pycolmap.Rigid3d(pycolmap.Rotation3d(R), t)
        )
        images = []
        for i in members:
            cam = views[i].camera
            image_of_view[i] = len(image_of_view) + 1
            keypoints = to_colmap_px(skew_fix[cam], obs_px[i, seen[i]])
            image = pycolmap.Image(
                name=f"{cam.lower()}_{k:02d}",
                keypoints=keypoints.reshape(-1, 2),
                camera_id=CAMERA_IDS[cam],
                image_id=image_of_view[i],
            )
            image.frame_id = k + 1
            frame.add_data_id(image.data_id)
            images.append(image)
        rec.add_frame(frame)
        for image in images:
            rec.add_image(image)
        rec.register_frame(k + 1)
    point2d_index = np.cumsum(seen, axis=1) - 1  # (V, n): index among that view's keypoints
    for j, point in enumerate(points_um):
        track = pycolmap.Track()
        for i in np.flatnonzero(seen[:, j]):
            track.add_element(image_of_view[int(i)], int(point2d_index[i, j]))
        rec.add_point3D(point, track)
    return rec


def observation_maps(views: tuple[SweepView, ...]) -> dict[str, np.ndarray]:
    """Per camera the (3, 3) map K0 K^-1 that takes its pixels (index convention) to the
    skew-free PINHOLE camera of the Reconstruction (K0 is K without its skew)."""
    out = {}
    for cam in CAMERA_IDS:
        K, _, _ = decompose(next(v for v in views if v.camera == cam).P)
        K0 = np.array([[K[0, 0], 0.0, K[0, 2]], [0.0, K[1, 1], K[1, 2]], [0.0, 0.0, 1.0]])
        out[cam] = K0 @ np.linalg.inv(K)
    return out


def to_colmap_px(fix: np.ndarray, m_px: np.ndarray) -> np.ndarray:
    """(n, 2) pixels (index convention) mapped by ``fix`` into COLMAP's (centres at + 0.5)."""
    m = np.c_[np.asarray(m_px, np.float64).reshape(-1, 2), np.ones(len(m_px))] @ fix.T
    return m[:, :2] / m[:, 2:] + HALF_PIXEL


def from_colmap_px(fix: np.ndarray, m_colmap: np.ndarray) -> np.ndarray:
    """The inverse of `to_colmap_px`."""
    m = np.asarray(m_colmap, np.float64).reshape(-1, 2) - HALF_PIXEL
    m = np.c_[m, np.ones(len(m))] @ np.linalg.inv(fix).T
    return m[:, :2] / m[:, 2:]


def refine_points(rec, *, num_threads: int = 1) -> np.ndarray:
    """Bundle-adjust the points alone (poses, rig, intrinsics held); (n, 3) in insertion order.

    One thread by default: a sweep's few thousand points take well under a second, and one
    thread makes the result reproducible to the bit.
    """
    import pycolmap

    options = pycolmap.BundleAdjustmentOptions()
    options.ceres.solver_options.num_threads = num_threads
    for name in (
        "refine_focal_length",
        "refine_principal_point",
        "refine_extra_params",
        "refine_rig_from_world",
        "refine_sensor_from_rig",
    ):
        setattr(options, name, False)
    options.print_summary = False
    pycolmap.bundle_adjustment(rec, options)
    return np.array([rec.point3D(i).xyz for i in sorted(rec.point3D_ids())])
