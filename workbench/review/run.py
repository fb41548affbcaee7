"""The review stage: every bond of a results folder rendered, and the review sheet written.

Layout of ``OUT``: ``index.html`` (the sheet), ``reviews.csv`` (decisions, see
`workbench.review.decisions`) and per bond ``bonds/<id>/`` with ``c1.png``, ``c2.png`` (the
overlays), ``top.png``, ``side.png``, ``oblique.png``, ``turntable.gif``, ``scene.html`` (the
interactive vtk.js view), ``index.html`` (the bond's page) and ``review.json`` (the sheet's
row and the hash of the result it shows, so an unchanged bond is not rendered again).
"""

from __future__ import annotations

import hashlib
import json
import logging
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2

from recon.errors import FormatError, InputError
from recon.io.calib import read_calib
from recon.io.dataset import Dataset, read_dataset
from recon.io.jsonfile import load_json, write_json
from recon.io.summary import read_summary
from workbench.review import sheet
from workbench.review.bond import gather_bond
from workbench.review.decisions import latest_decisions
from workbench.review.files import write_rgb_png
from workbench.review.metrics import bond_row
from workbench.review.overlay import draw_overlays
from workbench.review.scene import export_interactive, render_views, scene_geometry

logger = logging.getLogger("fiberbond.review")

THUMB_PX = 240


@dataclass(frozen=True)
class ReviewConfig:
    """What the review renders."""

    width_px: int = 1024
    """Width of the 3D views (px); their height is three quarters of it."""
    gif_frames: int = 24
    """Frames of the turntable GIF (0: no GIF)."""
    overlay_px: int = 1200
    """Longer side of the 2D overlays (px)."""
    interactive: bool = True
    """Write each bond's self-contained interactive vtk.js page."""


@dataclass(frozen=True)
class ReviewInputs:
    """Where a review finds its results, their dataset and calibration."""

    results_dir: Path  # holds <id>.json and summary.json
    dataset: Dataset
    calib: Path
    multiview_dir: Path | None  # holds <id>/multiview.json of cross-checks, if any


def locate_inputs(
    source: Path,
    *,
    dataset: Path | None = None,
    calib: Path | None = None,
    multiview_dir: Path | None = None,
) -> ReviewInputs:
    """Find the results under ``source``: a ``detect --dataset`` folder, a pipeline run's
    ``detect/`` or a study's ``results/``.

    A ``detect --dataset`` folder's ``summary.json`` names the dataset and calibration its
    results were made with (a relative path is tried from the working directory, then from
    the folder); ``dataset`` and ``calib`` override them. A study's results need ``dataset``;
    their calibration is the dataset's own unless ``calib`` is given.
    """
    for candidate in (source, source / "detect", source / "results"):
        if (candidate / "summary.json").is_file():
            try:
                summary = read_summary(candidate / "summary.json")
            except FormatError as exc:
                if exc.key == "format":  # a study's own summary.json: look further
                    continue
                raise
            dataset_path = dataset or _resolve(candidate, summary.dataset, "dataset")
            calib_path = calib or _resolve(candidate, summary.calib, "calib")
            return _inputs(candidate, dataset_path, calib_path, multiview_dir)
    if any((source / "results").glob("*.json")):
        if dataset is None:
            raise InputError(
                source, "a study's results: name their dataset with --dataset", key="--dataset"
            )
        return _inputs(source / "results", dataset, calib, multiview_dir)
    raise InputError(
        source,
        "no detection results here: expected summary.json of `detect --dataset` in it or in "
        "its detect/ (a pipeline run), or a study's results/",
    )


def _inputs(
    results: Path, dataset: Path, calib: Path | None, multiview_dir: Path | None
) -> ReviewInputs:
    data = read_dataset(dataset / "dataset.json" if dataset.is_dir() else dataset)
    return ReviewInputs(results, data, calib or data.calib, multiview_dir)


def _resolve(folder: Path, value: str, key: str) -> Path:
    for base in (Path.cwd(), folder):
        if (base / value).exists():
            return base / value
    raise FormatError(
        folder / "summary.json", f"names a path that does not exist: {value}", key=key
    )


def review_results(
    source: Path,
    out: Path,
    *,
    config: ReviewConfig,
    workers: int,
    overwrite: bool = False,
    dataset: Path | None = None,
    calib: Path | None = None,
    multiview_dir: Path | None = None,
) -> Path:
    """Render every bond of the results under ``source`` into ``out``; return the sheet's path.

    Bonds whose result is unchanged since their last review are not rendered again (unless
    ``overwrite``). A bond that cannot be reviewed (a missing image, say) gets a row with its
    error; the others go on.
    """
    inputs = locate_inputs(source, dataset=dataset, calib=calib, multiview_dir=multiview_dir)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [
        _Job(inputs.results_dir / f"{e.id}.json", e.id, inputs, out, config, overwrite)
        for e in inputs.dataset.bonds
        if (inputs.results_dir / f"{e.id}.json").is_file()
    ]
    if workers > 1 and len(jobs) > 1:
        context = multiprocessing.get_context("spawn")  # VTK's GL state does not survive fork
        with ProcessPoolExecutor(workers, mp_context=context) as pool:
            rows = list(pool.map(_review_one, jobs))
    else:
        rows = [_review_one(job) for job in jobs]
    return sheet.write_index(out, rows, latest_decisions(out / "reviews.csv"))


@dataclass(frozen=True)
class _Job:
    result_path: Path
    bond_id: str
    inputs: ReviewInputs
    out: Path
    config: ReviewConfig
    overwrite: bool


def _review_one(job: _Job) -> dict[str, Any]:
    """Render one bond (or reuse its renders); return its sheet row."""
    folder = job.out / "bonds" / job.bond_id
    stamp = folder / "review.json"
    digest = hashlib.sha256(job.result_path.read_bytes()).hexdigest()
    if not job.overwrite and stamp.is_file():
        previous = load_json(stamp)
        if previous.get("result_sha256") == digest and previous.get("config") == _config(job):
            return previous["row"]
    try:
        row = _render_bond(job, folder)
    except (InputError, OSError) as exc:
        logger.warning("bond %s: %s", job.bond_id, exc)
        return {"id": job.bond_id, "verdict": "error", "error": str(exc)}
    write_json(stamp, {"result_sha256": digest, "config": _config(job), "row": row})
    return row


def _config(job: _Job) -> dict[str, Any]:
    c = job.config
    return {"width_px": c.width_px, "gif_frames": c.gif_frames, "overlay_px": c.overlay_px,
            "interactive": c.interactive}  # fmt: skip


def _render_bond(job: _Job, folder: Path) -> dict[str, Any]:
    inputs = job.inputs
    entry = inputs.dataset.bond(job.bond_id)
    multiview = None
    if inputs.multiview_dir is not None:
        multiview = inputs.multiview_dir / job.bond_id / "multiview.json"
    bond = gather_bond(job.result_path, entry, read_calib(inputs.calib), multiview_path=multiview)
    folder.mkdir(parents=True, exist_ok=True)
    overlays = draw_overlays(bond, max_px=job.config.overlay_px)
    for name, image in zip(("c1", "c2"), overlays, strict=True):
        write_rgb_png(folder / f"{name}.png", image)
        scale = THUMB_PX / max(image.shape[:2])
        thumb = cv2.resize(image, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
        write_rgb_png(folder / f"{name}_thumb.png", thumb)
    geometry = scene_geometry(bond)
    size = (job.config.width_px, job.config.width_px * 3 // 4)
    views: dict[str, Path] = {}
    if geometry.fibers_um:
        views = render_views(geometry, folder, size=size, gif_frames=job.config.gif_frames)
        if job.config.interactive:
            views["interactive"] = export_interactive(geometry, folder / "scene.html", size=size)
    row = bond_row(bond)
    row["views"] = sorted(views)
    sheet.write_bond_page(folder, row, bond.result.params, _plan_numbers(bond))
    return row


def _plan_numbers(bond) -> dict[str, Any]:
    """The plan as the bond page lists it (points and targets in µm)."""
    grasp = bond.result.grasp
    if grasp is None:
        return {}
    numbers = {
        "primary fibre": grasp["primary_fiber"],
        "primary N (µm)": grasp["primary"][0],
        "primary S (µm)": grasp["primary"][1],
        "secondary W (µm)": grasp["secondary"],
        "β (deg)": grasp["beta_deg"],
        "summed distance (µm)": grasp["summed_distance_um"],
    }
    for frame, target in grasp.get("targets", {}).items():
        numbers[f"target {frame} (sensor µm)"] = target
    return {k: json.loads(json.dumps(v, default=lambda a: a.tolist())) for k, v in numbers.items()}


def default_workers() -> int:
    """The machine's cores (the review is parallel over bonds)."""
    return os.cpu_count() or 1
