"""The multi-view cross-check: reconstruct a bond from its rotary-stage sweep with pycolmap and
compare the stereo result with it.

`multiview_stage` writes, into its folder: ``colmap/`` (the Reconstruction in COLMAP's own
binary format, readable by COLMAP and its viewers), ``points.ply`` (the bundle-adjusted fibre
points, an Open3D point cloud) and ``multiview.json`` (the centrelines as a
``fiberbond-detect/1`` result: legal, no plan). `crosscheck_stage` compares a stereo result
with it into ``crosscheck.json``.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from recon.analyse import analyse_image
from recon.centreline import refine_fibers
from recon.errors import InputError
from recon.io.calib import read_calib
from recon.io.config import config_to_dict
from recon.io.images import read_image
from recon.io.jsonfile import write_json
from recon.io.result import TIMING_KEYS, DetectResult, read_result, write_result
from recon.io.sweep import read_sweep
from recon.io.truth import read_truth
from recon.multiview.colmap import refine_points, to_reconstruction
from recon.multiview.occlusion import half_widths_px
from recon.multiview.reconstruct import MultiviewConfig, ViewSkeleton, reconstruct_multiview
from recon.multiview.sift import SiftConfig, sift_reconstruction
from recon.multiview.views import sweep_views
from recon.params import PreprocessConfig
from recon.polyline import resample
from recon.types import Fibers3D
from workbench.study.morphology import bond_morphology

logger = logging.getLogger("fiberbond.crosscheck")

SUSPECT_UM = 15.0
CROSSCHECK_FORMAT = "fiberbond-crosscheck/1"
SIFT_ON_FIBER_UM = 10.0  # a SIFT point this close to a multi-view centreline is on a fibre
SIFT_COVER_UM = 20.0  # a centreline sample this close to a SIFT point on a fibre is covered
SIFT_MIN_POINTS = 10  # fewer SIFT points on the fibres than this: the path failed
SIFT_MIN_COVERAGE = 0.5  # a smaller share of the centrelines covered: the path failed


class NoMultiview(InputError):
    """A sweep read and analysed, but too few of its views show the bond to reconstruct it."""


def multiview_stage(
    sweep_path: Path,
    out: Path,
    *,
    preprocess: PreprocessConfig,
    config: MultiviewConfig,
    frame: str = "N",
) -> Path:
    """Reconstruct the bond of ``sweep.json`` from all its views; return ``multiview.json``.

    Raises
    ------
    InputError
        A bad sweep, calibration or image (naming the file).
    NoMultiview
        The reference view (C1 at angle 0) or too few others show the bond as legal.
    """
    start = time.perf_counter()
    sweep = read_sweep(sweep_path)
    calib = read_calib(sweep.calib)
    views = sweep_views(calib, frame, sweep.angles_rad)
    if not np.isclose(sweep.angles_rad, 0.0).any():
        raise InputError(
            sweep_path, "the sweep needs angle 0 (the stereo pair's pose)", key="angles_rad"
        )
    pixel_um = calib.pixel_size_um()
    skeletons = []
    for view in views:
        k = int(np.flatnonzero(sweep.angles_rad == view.angle_rad)[0])
        image = read_image(sweep.images[view.camera][k], size=calib.image_size)
        analysis = analyse_image(image, preprocess, pixel_size_um=pixel_um)
        bond = analysis.bond
        if bond is None:
            skeletons.append(ViewSkeleton(view, None))
            continue
        f, g = refine_fibers(image, bond.fibers_px, w_um=preprocess.W_um, pixel_size_um=pixel_um)
        widths = half_widths_px(analysis.binary, bond.fibers_px)
        skeletons.append(ViewSkeleton(view, (f.points_px, g.points_px), widths))
    skeletons.sort(key=lambda s: (s.view.angle_rad != 0.0, s.view.camera != "C1"))
    if calib.stage is None:
        raise InputError(calib.source, "a sweep needs the rotary stage's axis", key="stage")
    result = reconstruct_multiview(
        skeletons, frame=frame, plane_z_um=float(calib.stage.point_um[2]), config=config
    )
    if result is None:
        legal = sum(s.fibers_px is not None for s in skeletons)
        raise NoMultiview(
            sweep_path,
            f"no multi-view reconstruction: the bond is legal in {legal} of {len(skeletons)} "
            "views (C1 at angle 0 among them?) or a fibre was tracked through too few",
        )
    points = np.concatenate([result.points_um["A"], result.points_um["B"]])
    observations = np.concatenate(
        [result.observations_px["A"], result.observations_px["B"]], axis=1
    )
    rec = to_reconstruction(result.views, calib.image_size, points, observations)
    refined = refine_points(rec)
    out.mkdir(parents=True, exist_ok=True)
    (out / "colmap").mkdir(exist_ok=True)
    rec.write(str(out / "colmap"))
    _write_point_cloud(out / "points.ply", refined)
    seconds = time.perf_counter() - start
    timing: dict[str, float] = dict.fromkeys(TIMING_KEYS, 0.0)
    timing["reconstruct"] = timing["total"] = seconds
    fibers = result.fibers
    detect = DetectResult(
        frame=frame,
        legal=True,
        graspable=None,
        reason=None,
        fibers_um={"A": fibers.fiber_a_um, "B": fibers.fiber_b_um},
        bond_point_um=fibers.bond_point_um,
        grasp=None,
        alpha_rad=None,
        params={
            **config_to_dict(preprocess),
            **config_to_dict(config),
            "views": len(skeletons),
            "views_used": len(result.views),
        },
        timing_s=timing,
    )
    return write_result(out / "multiview.json", detect)


def _write_point_cloud(path: Path, points_um: np.ndarray) -> Path:
    import open3d as o3d

    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points_um, np.float64)))
    partial = path.with_name(f".{path.name}.partial.ply")
    if not o3d.io.write_point_cloud(partial, cloud):
        raise InputError(path, "could not write the point cloud")
    partial.replace(path)
    return path


def sift_stage(
    sweep_path: Path,
    out: Path,
    multiview: Fibers3D,
    *,
    config: SiftConfig,
    truth_lines: dict[str, np.ndarray] | None,
) -> dict[str, object]:
    """pycolmap's own SIFT, matching and known-pose triangulation of every view of the sweep.

    Writes the Reconstruction with the SIFT points to ``out/sift/`` and returns the report of
    `crosscheck.json`'s ``sift``: what SIFT found and how much of the fibres it covers. It
    ``failed`` when fewer than `SIFT_MIN_POINTS` points lie within `SIFT_ON_FIBER_UM` of the
    multi-view centrelines or they cover less than `SIFT_MIN_COVERAGE` of their length (a
    centreline sample within `SIFT_COVER_UM` of such a point is covered).
    """
    sweep = read_sweep(sweep_path)
    calib = read_calib(sweep.calib)
    views = tuple(sweep_views(calib, multiview.frame, sweep.angles_rad))
    images = [
        read_image(sweep.images[v.camera][_angle_index(sweep.angles_rad, v.angle_rad)],
                   size=calib.image_size)
        for v in views
    ]  # fmt: skip
    known = to_reconstruction(
        views, calib.image_size, np.zeros((0, 3)), np.zeros((len(views), 0, 2))
    )
    rec, outcome = sift_reconstruction(images, views, calib.image_size, known, config=config)
    (out / "sift").mkdir(parents=True, exist_ok=True)
    rec.write(str(out / "sift"))
    lines = (multiview.fiber_a_um, multiview.fiber_b_um)
    points = outcome.points_um
    if len(points):
        to_line = np.min([nearest_um(points, line) for line in lines], axis=0)
    else:
        to_line = np.zeros(0)
    on = points[to_line <= SIFT_ON_FIBER_UM]
    samples = np.concatenate([resample(line, 5.0) for line in lines])
    covered = 0.0
    if len(on):
        covered = float(np.mean(_nearest_point_um(samples, on) <= SIFT_COVER_UM))
    to_truth = None
    if truth_lines is not None and len(on):
        to_truth = float(np.median(np.min([nearest_um(on, t) for t in truth_lines.values()], 0)))
    why = None
    if len(on) < SIFT_MIN_POINTS:
        why = f"{len(on)} SIFT points on the fibres (fewer than {SIFT_MIN_POINTS})"
    elif covered < SIFT_MIN_COVERAGE:
        why = (
            f"the SIFT points cover {covered:.0%} of the fibres (less than {SIFT_MIN_COVERAGE:.0%})"
        )
    if why is not None:
        logger.warning("%s: the SIFT path failed on the fibres: %s", sweep_path, why)
    return {
        "keypoints_median": int(np.median(outcome.keypoints)),
        "image_pairs": outcome.image_pairs,
        "verified_pairs": outcome.verified_pairs,
        "points": len(points),
        "points_on_fibers": len(on),
        "coverage": covered,
        "median_to_multiview_um": float(np.median(to_line[to_line <= SIFT_ON_FIBER_UM]))
        if len(on)
        else None,
        "median_to_truth_um": to_truth,
        "reprojection_px": outcome.reprojection_px,
        "failed": why is not None,
        "why": why,
    }


def _angle_index(angles_rad: np.ndarray, angle_rad: float) -> int:
    return int(np.flatnonzero(angles_rad == angle_rad)[0])


def _nearest_point_um(queries_um: np.ndarray, points_um: np.ndarray) -> np.ndarray:
    """Distance from each query to the nearest of the (m, 3) points (an Open3D KD-tree)."""
    import open3d as o3d

    search = o3d.core.nns.NearestNeighborSearch(
        o3d.core.Tensor.from_numpy(np.ascontiguousarray(points_um, np.float64))
    )
    search.knn_index()
    queries = np.ascontiguousarray(np.asarray(queries_um, np.float64).reshape(-1, 3))
    _, squared = search.knn_search(o3d.core.Tensor.from_numpy(queries), 1)
    return np.sqrt(squared.numpy()[:, 0])


@dataclass(frozen=True)
class CrossCheck:
    """Stereo against multi-view (and each against the truth where there is one), µm."""

    stereo_vs_multiview_mean_um: float
    stereo_vs_multiview_hausdorff_um: float
    max_grasp_point_disagreement_um: float | None
    bond_point_disagreement_um: float
    bond_height_stereo_um: float
    bond_height_multiview_um: float
    suspect: bool
    per_fiber: dict[str, dict[str, float]]
    multiview_vs_truth_median_um: float | None = None
    stereo_vs_truth_median_um: float | None = None


def one_sided_um(a_um: np.ndarray, b_um: np.ndarray) -> np.ndarray:
    """Distance from each point of polyline ``a`` to polyline ``b`` (both sampled every 0.5 µm)."""
    return nearest_um(resample(a_um, 0.5), b_um)


def nearest_um(points_um: np.ndarray, polyline_um: np.ndarray) -> np.ndarray:
    """Distance from each of the (n, 3) points to the polyline sampled every 0.5 µm, (n,).

    An Open3D KD-tree over the polyline's samples answers all the queries in one batch; the
    sampling makes the distance at most 0.25 µm longer than the exact point-to-segment one.
    """
    import open3d as o3d

    samples = o3d.core.Tensor.from_numpy(
        np.ascontiguousarray(resample(polyline_um, 0.5), np.float64)
    )
    search = o3d.core.nns.NearestNeighborSearch(samples)
    search.knn_index()
    queries = np.ascontiguousarray(np.asarray(points_um, np.float64).reshape(-1, 3))
    _, squared = search.knn_search(o3d.core.Tensor.from_numpy(queries), 1)
    return np.sqrt(squared.numpy()[:, 0])


def bond_height_um(fibers: Fibers3D) -> float:
    """At the bond point's xy, the z of the upper fibre's centreline minus the lower one's.

    Measured as the study measures it (`workbench.study.morphology.bond_morphology`).
    """
    return bond_morphology(
        fibers.fiber_a_um, fibers.fiber_b_um, fibers.bond_point_um
    ).bond_height_um


def compare(
    stereo: DetectResult,
    multiview: Fibers3D,
    *,
    truth_lines: dict[str, np.ndarray] | None,
    threshold_um: float = SUSPECT_UM,
) -> CrossCheck:
    """Compare a stereo result with the multi-view centrelines of the same bond (one frame).

    Per fibre the symmetric mean and the Hausdorff distance (Open3D KD-tree queries); at each
    grasp point of the stereo plan its distance to the multi-view centreline of its fibre;
    the stereo bond point's distance to the nearer multi-view centreline. ``suspect`` when a
    grasp point or the bond point (from which Condition 2's distances are measured) is further
    than ``threshold_um`` from the multi-view answer.
    """
    if stereo.fibers_um is None or stereo.bond_point_um is None:
        raise InputError(stereo.source, "the stereo result has no fibres to check", key="fibers")
    mv = {"A": multiview.fiber_a_um, "B": multiview.fiber_b_um}
    per_fiber = {}
    for name in ("A", "B"):
        ab = one_sided_um(stereo.fibers_um[name], mv[name])
        ba = one_sided_um(mv[name], stereo.fibers_um[name])
        per_fiber[name] = {
            "mean_um": 0.5 * (float(ab.mean()) + float(ba.mean())),
            "hausdorff_um": float(max(ab.max(), ba.max())),
        }
    hausdorff = max(f["hausdorff_um"] for f in per_fiber.values())
    grasp_gap = None
    if stereo.grasp is not None:
        primary = stereo.grasp["primary_fiber"]
        secondary = "B" if primary == "A" else "A"
        points = [*stereo.grasp["primary"], stereo.grasp["secondary"]]
        owners = [primary, primary, secondary]
        grasp_gap = max(
            float(nearest_um(np.asarray(point), mv[owner])[0])
            for point, owner in zip(points, owners, strict=True)
        )
    # to the nearer multi-view centreline: along the fibres the bond point of a shallow
    # crossing is poorly defined, across them (in depth) it is what the grippers need
    bond_gap = min(float(nearest_um(stereo.bond_point_um, line)[0]) for line in mv.values())
    stereo_fibers = Fibers3D(
        multiview.frame, stereo.fibers_um["A"], stereo.fibers_um["B"], stereo.bond_point_um
    )
    check = CrossCheck(
        stereo_vs_multiview_mean_um=float(np.mean([f["mean_um"] for f in per_fiber.values()])),
        stereo_vs_multiview_hausdorff_um=hausdorff,
        max_grasp_point_disagreement_um=grasp_gap,
        bond_height_stereo_um=bond_height_um(stereo_fibers),
        bond_height_multiview_um=bond_height_um(multiview),
        bond_point_disagreement_um=bond_gap,
        suspect=bool(max(grasp_gap or 0.0, bond_gap) > threshold_um),
        per_fiber=per_fiber,
    )
    if truth_lines is None:
        return check
    return dataclasses.replace(
        check,
        multiview_vs_truth_median_um=median_to_truth_um(mv, truth_lines),
        stereo_vs_truth_median_um=median_to_truth_um(stereo.fibers_um, truth_lines),
    )


def median_to_truth_um(lines: dict[str, np.ndarray], truth_lines: dict[str, np.ndarray]) -> float:
    """Median distance of both fibres' points to their true centrelines (the cheaper naming)."""
    namings = (("A", "B"), ("B", "A"))
    distances = [
        [one_sided_um(lines[a], truth_lines[t]) for a, t in zip(("A", "B"), naming, strict=True)]
        for naming in namings
    ]
    best = min(distances, key=lambda d: sum(float(x.mean()) for x in d))
    return float(np.median(np.concatenate(best)))


def crosscheck_stage(
    sweep_path: Path,
    stereo_path: Path,
    out: Path,
    *,
    preprocess: PreprocessConfig,
    config: MultiviewConfig,
    threshold_um: float = SUSPECT_UM,
    sift: SiftConfig | None = None,
) -> tuple[Path, CrossCheck]:
    """Reconstruct the sweep and compare the stereo result with it into ``crosscheck.json``.

    With ``sift``, `sift_stage` runs too and its report is ``crosscheck.json``'s ``sift``.
    """
    return crosscheck_bond(
        sweep_path, read_result(stereo_path), out, preprocess=preprocess, config=config,
        threshold_um=threshold_um, stereo_label=str(stereo_path), sift=sift,
    )  # fmt: skip


def crosscheck_bond(
    sweep_path: Path,
    stereo: DetectResult,
    out: Path,
    *,
    preprocess: PreprocessConfig,
    config: MultiviewConfig,
    threshold_um: float = SUSPECT_UM,
    stereo_label: str,
    sift: SiftConfig | None = None,
) -> tuple[Path, CrossCheck]:
    """`crosscheck_stage` of a stereo result in memory (``stereo_label`` names it in the file)."""
    multiview = read_result(
        multiview_stage(sweep_path, out, preprocess=preprocess, config=config, frame=stereo.frame)
    )
    sweep = read_sweep(sweep_path)
    truth_lines = None
    if sweep.truth is not None:
        truth = read_truth(sweep.truth)
        truth_lines = {n: truth.fibers[n].centerline_um for n in ("A", "B")}
    fibers = multiview.fibers_um
    if fibers is None or multiview.bond_point_um is None:
        raise InputError(multiview.source, "expected the multi-view fibres", key="fibers")
    mv = Fibers3D(stereo.frame, fibers["A"], fibers["B"], multiview.bond_point_um)
    check = compare(stereo, mv, truth_lines=truth_lines, threshold_um=threshold_um)
    doc = {
        "format": CROSSCHECK_FORMAT,
        "stereo": stereo_label,
        "sweep": str(sweep_path),
        "threshold_um": threshold_um,
        **asdict(check),
    }
    if sift is not None:
        doc["sift"] = sift_stage(sweep_path, out, mv, config=sift, truth_lines=truth_lines)
    return write_json(out / "crosscheck.json", doc), check
