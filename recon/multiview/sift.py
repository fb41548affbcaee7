"""The second, independent path: pycolmap's own SIFT features, matching and triangulation of a
sweep with the known poses (no skeleton, no epipolar tracking of ours).

Every view's SIFT keypoints (extracted on the CPU) go into a COLMAP database holding the same
cameras, rig, frames and images as the Reconstruction of the known geometry
(`recon.multiview.colmap.to_reconstruction`); pycolmap matches all pairs exhaustively and
verifies them geometrically, then triangulates the verified matches with every pose, the rig
and the intrinsics held (`pycolmap.triangulate_points`). The keypoints are mapped like the
skeleton observations (skew removed exactly, COLMAP pixel centres).

On smooth white fibres on a dark field SIFT finds corners: the fibre ends, the crossing, dust,
so the path often fails there (few keypoints, pairs that do not verify, points off the
fibres); `SiftOutcome` says how it went, and the cross-check reports it rather than hiding it.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from recon.multiview.colmap import CAMERA_IDS, HALF_PIXEL, observation_maps, to_colmap_px
from recon.multiview.views import SweepView


@dataclass(frozen=True)
class SiftConfig:
    """Parameters of the SIFT path (`--sift`)."""

    first_octave: int = 0
    """SIFT's first octave: -1 doubles the image (COLMAP's default, about 4x the time), 0 works
    on it at full resolution; fibres are tens of pixels wide, so nothing is lost at 0."""
    max_num_features: int = 8192
    """Most keypoints per image."""
    min_num_inliers: int = 15
    """Fewest inlier matches for an image pair to count as verified (COLMAP's default)."""
    max_error_px: float = 4.0
    """Largest reprojection error of a triangulated observation (px, COLMAP's default)."""
    min_angle_deg: float = 1.0
    """Smallest triangulation angle (degrees): the views of one camera at neighbouring stage
    angles are only 0.25-2 degrees apart, C1 and C2 about 8."""
    num_threads: int = 1
    """Threads of extraction, matching and triangulation (1: reproducible)."""


@dataclass(frozen=True)
class SiftOutcome:
    """What the SIFT path found in one sweep."""

    keypoints: np.ndarray  # (V,) int, keypoints per view
    verified_pairs: int  # image pairs whose matches passed the geometric verification
    image_pairs: int  # image pairs matched
    points_um: np.ndarray  # (n, 3) triangulated points, µm in the views' frame
    track_lengths: np.ndarray  # (n,) int, images observing each point
    reprojection_px: float | None  # mean reprojection error of the points (None without any)


def sift_features(images: list[np.ndarray], config: SiftConfig) -> list[tuple[np.ndarray, Any]]:
    """Per (H, W) uint8 image its keypoints (m, 2) in COLMAP's pixel convention and its
    pycolmap descriptors."""
    import pycolmap

    options = pycolmap.FeatureExtractionOptions(num_threads=config.num_threads)
    options.sift.first_octave = config.first_octave
    options.sift.max_num_features = config.max_num_features
    extractor = pycolmap.FeatureExtractor.create(options, pycolmap.Device.cpu)
    out = []
    for image in images:
        keypoints, descriptors = extractor.extract_from_uint8_array(np.ascontiguousarray(image))
        xy = np.array([[k.x, k.y] for k in keypoints], dtype=np.float64).reshape(-1, 2)
        out.append((xy, descriptors))
    return out


def sift_reconstruction(
    images: list[np.ndarray],
    views: tuple[SweepView, ...],
    size: tuple[int, int],
    rec,
    *,
    config: SiftConfig,
) -> tuple[Any, SiftOutcome]:
    """Triangulate the SIFT matches of the views with their known poses.

    Parameters
    ----------
    images : the V images, in the order of ``views``.
    views : the V views (both cameras at every angle).
    size : (width, height) of the images.
    rec : the views' Reconstruction (`to_reconstruction`), whose cameras, rig, frames and
        images (ids and names) the database copies; it is not changed.

    Returns
    -------
    The Reconstruction with the SIFT points, and the outcome.
    """
    import pycolmap

    fix = observation_maps(views)
    features = sift_features(images, config)
    image_ids = _image_ids(rec, views)
    with tempfile.TemporaryDirectory(prefix="fiberbond-sift-") as tmp:
        database = Path(tmp) / "database.db"
        with pycolmap.Database.open(database) as db:
            for camera in rec.cameras.values():
                db.write_camera(camera, use_camera_id=True)
            for rig in rec.rigs.values():
                db.write_rig(rig, use_rig_id=True)
            for frame in rec.frames.values():
                db.write_frame(frame, use_frame_id=True)
            for view, image_id, (xy, descriptors) in zip(views, image_ids, features, strict=True):
                image = rec.image(image_id)
                db.write_image(
                    pycolmap.Image(
                        name=image.name,
                        camera_id=image.camera_id,
                        image_id=image_id,
                        frame_id=image.frame_id,
                    ),
                    use_image_id=True,
                )
                keypoints = to_colmap_px(fix[view.camera], xy - HALF_PIXEL)
                db.write_keypoints(image_id, keypoints.astype(np.float32))
                db.write_descriptors(image_id, descriptors)
        matching = pycolmap.FeatureMatchingOptions(num_threads=config.num_threads)
        verification = pycolmap.TwoViewGeometryOptions(min_num_inliers=config.min_num_inliers)
        with _quiet_stderr():
            pycolmap.match_exhaustive(
                database,
                matching_options=matching,
                verification_options=verification,
                device=pycolmap.Device.cpu,
            )
        with pycolmap.Database.open(database) as db:
            verified = db.num_verified_image_pairs()
            matched = db.num_matched_image_pairs()
        known = pycolmap.Reconstruction(rec)
        options = _triangulation_options(config)
        (Path(tmp) / "model").mkdir()
        with _quiet_stderr():
            out = pycolmap.triangulate_points(
                known, database, tmp, Path(tmp) / "model", clear_points=True, options=options
            )
    ids = sorted(out.point3D_ids())
    points = np.array([out.point3D(i).xyz for i in ids]).reshape(-1, 3)
    lengths = np.array([out.point3D(i).track.length() for i in ids], dtype=int)
    outcome = SiftOutcome(
        keypoints=np.array([len(xy) for xy, _ in features], dtype=int),
        verified_pairs=int(verified),
        image_pairs=int(matched),
        points_um=points,
        track_lengths=lengths,
        reprojection_px=float(out.compute_mean_reprojection_error()) if ids else None,
    )
    return out, outcome


def _image_ids(rec, views: tuple[SweepView, ...]) -> list[int]:
    """The Reconstruction's image id of each view (its frame's angle and its camera)."""
    angles = sorted({v.angle_rad for v in views})
    by_key = {(rec.image(i).frame_id, rec.image(i).camera_id): i for i in rec.images}
    return [by_key[(angles.index(v.angle_rad) + 1, CAMERA_IDS[v.camera])] for v in views]


def _triangulation_options(config: SiftConfig):
    import pycolmap

    options = pycolmap.IncrementalPipelineOptions()
    options.num_threads = config.num_threads
    # f/W of these optics is about 17: above COLMAP's default 10 every camera counts as bogus
    # and no point is made (the top-level option overrides the triangulator's)
    options.max_focal_length_ratio = 100.0
    options.triangulation.max_focal_length_ratio = 100.0
    options.triangulation.ignore_two_view_tracks = False
    options.triangulation.min_angle = config.min_angle_deg
    options.triangulation.merge_max_reproj_error = config.max_error_px
    options.triangulation.complete_max_reproj_error = config.max_error_px
    options.mapper.filter_max_reproj_error = config.max_error_px
    options.mapper.filter_min_tri_angle = config.min_angle_deg
    options.ba_refine_focal_length = False
    options.ba_refine_principal_point = False
    options.ba_refine_extra_params = False
    options.ba_refine_sensor_from_rig = False  # else C2 moves (5.9 µm in a test)
    return options


@contextlib.contextmanager
def _quiet_stderr() -> Iterator[None]:
    """COLMAP's C++ log ignores its log level; only redirecting descriptor 2 silences it."""
    saved = os.dup(2)
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 2)
            yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)
