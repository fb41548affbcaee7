"""Benchmark the reconstruction stages on full-resolution frames; print a table, write JSON.

Run from the repository root (it imports the test-image generator from ``tests``)::

    NUMBA_CACHE_DIR=.numba_cache .venv/bin/python -m scripts.bench_recon [--dataset DIR]
        [--n 6] [--seed 2024] [--scale 1.0] [--json bench.json]

Without ``--dataset`` it draws ``--n`` legal bonds with ``tests/recon/_images.py``; with it,
it reads every C1 and C2 image of a ``dataset.json`` (FORMATS.md) and takes the pixel size from
its calibration. Each stage in `IMAGE_STAGES` is timed on every image and adds its columns to
the image's row; stages that work on a stereo pair can be added to `PAIR_STAGES` (they get
both views' analyses) and their columns join the pair's row.

Where the truth is known (drawn strokes, or a dataset's ``truth.json`` projected through its
calibration), `stage_accuracy` scores the analysis: legal/illegal agreement, the symmetric
mean distance between F, F' and the true fibres (px), and how far the true fibre ends are from
the skeleton's end points (px). ``--variants paper,ignore-small`` repeats everything per
threshold variant and prints one summary line each; ``--skip-literal`` leaves out the slow
literal loop when only accuracy is wanted.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import time
import tracemalloc
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import KDTree

from recon.analyse import ImageAnalysis, PreprocessConfig, analyse_image
from recon.calib import read_calib
from recon.camera import project
from recon.dataset import read_dataset
from recon.images import read_image
from recon.jsonio import write_json
from recon.preprocess import threshold_fast, threshold_literal
from recon.truth import read_truth


@dataclass
class Frame:
    """One image to benchmark, and what the stages found on it."""

    name: str
    image: np.ndarray  # (H, W) uint8
    pixel_size_um: float
    truth_px: tuple[np.ndarray, ...] | None = None  # true fibres, each (K, 2) [u, v]
    legal: bool | None = None
    analysis: ImageAnalysis | None = None
    row: dict[str, Any] = field(default_factory=dict)


ImageStage = Callable[[Frame, PreprocessConfig], dict[str, Any]]
PairStage = Callable[[Frame, Frame, PreprocessConfig], dict[str, Any]]


def stage_threshold(frame: Frame, config: PreprocessConfig) -> dict[str, Any]:
    """Literal loop vs one-pass flood: times, levels walked, speed-up, identical output."""
    kwargs = dict(
        low_dn=config.T,
        diameter_px=config.D_px,
        variant=config.variant,
        arm_px=max(1, round(config.arm_um / frame.pixel_size_um)),
        margin_dn=config.margin_dn,
    )
    t0 = time.perf_counter()
    literal = threshold_literal(frame.image, **kwargs)  # type: ignore[arg-type]
    t1 = time.perf_counter()
    fast = threshold_fast(frame.image, **kwargs)  # type: ignore[arg-type]
    t2 = time.perf_counter()
    same = literal.threshold_dn == fast.threshold_dn and np.array_equal(literal.binary, fast.binary)
    return {
        "levels": literal.levels_walked,
        "thr_dn": fast.threshold_dn,
        "literal_s": t1 - t0,
        "fast_s": t2 - t1,
        "speedup": (t1 - t0) / (t2 - t1),
        "same": same,
    }


def stage_analyse(frame: Frame, config: PreprocessConfig) -> dict[str, Any]:
    """The whole per-image analysis with its step timings, and its traced peak memory."""
    t0 = time.perf_counter()
    frame.analysis = analyse_image(frame.image, config, pixel_size_um=frame.pixel_size_um)
    wall = time.perf_counter() - t0
    # Tracing slows Python code several-fold: measure memory on a second, untimed run.
    tracemalloc.start()
    analyse_image(frame.image, config, pixel_size_um=frame.pixel_size_um)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    t = frame.analysis.timings_s
    return {
        "reason": frame.analysis.reason or "legal",
        "clean_s": t.get("clean", 0.0),
        "thin_s": t.get("thin", 0.0),
        "graph_s": t.get("graph", 0.0),
        "skel+graph_s": t.get("thin", 0.0) + t.get("graph", 0.0) + t.get("sort", 0.0),
        "analyse_s": wall,
        "peak_MB": peak / 1e6,
    }


def stage_accuracy(frame: Frame, config: PreprocessConfig) -> dict[str, Any]:
    """Score the analysis against the truth: agreement, centreline and end-point errors (px)."""
    if frame.truth_px is None or frame.analysis is None:
        return {}
    legal = frame.analysis.reason is None
    row: dict[str, Any] = {"agree": legal == frame.legal}
    bond = frame.analysis.bond
    if bond is None or not frame.legal:
        return row
    trees = [KDTree(_dense(t)) for t in frame.truth_px[:2]]
    errors = []
    for fibre in bond.fibers_px:
        there = [float(np.mean(tree.query(fibre)[0])) for tree in trees]
        k = int(np.argmin(there))
        back = float(np.mean(KDTree(fibre).query(_dense(frame.truth_px[k]))[0]))
        errors.append((there[k] + back) / 2)
    ends = np.array([t[[0, -1]] for t in frame.truth_px[:2]]).reshape(-1, 2)
    miss = np.min(np.linalg.norm(ends[:, None] - bond.end_points_px[None], axis=2), axis=1)
    row.update(err_px=float(np.mean(errors)), end_px=float(np.max(miss)))
    return row


IMAGE_STAGES: list[ImageStage] = [stage_threshold, stage_analyse, stage_accuracy]
PAIR_STAGES: list[PairStage] = []


def drawn_frames(n: int, seed: int, scale: float) -> list[Frame]:
    """Legal bonds drawn by the test generator, seeded per frame, sensor noise 0.5-3 DN.

    Less noise leaves fewer fragments breaking off the edges, so the loop walks more levels.
    """
    from tests.recon._images import make_case

    frames = []
    noise = np.linspace(3.0, 0.5, n)
    for k, child in enumerate(np.random.SeedSequence(seed).spawn(n)):
        rng = np.random.default_rng(child)
        drawn = make_case("cross", rng, scale=scale, noise_dn=float(noise[k]))
        frames.append(
            Frame(f"drawn{k:02d}", drawn.image, drawn.pixel_size_um, drawn.strokes_px, True)
        )
    return frames


def dataset_frames(folder: Path) -> list[Frame]:
    """Every C1 and C2 image of a dataset, in pairs (C1 then C2)."""
    dataset = read_dataset(folder / "dataset.json")
    calib = read_calib(dataset.calib)
    pixel_um = calib.pixel_size_um()
    frames = []
    for bond in dataset.bonds:
        truth = read_truth(bond.truth) if bond.truth is not None else None
        for camera in ("C1", "C2"):
            image = read_image(bond.images[camera], size=calib.image_size)
            fibres = None
            if truth is not None and truth.frame in calib.P[camera]:
                P = calib.P[camera][truth.frame]
                fibres = tuple(project(P, f.centerline_um) for f in truth.fibers.values())
            legal = None if truth is None else truth.legal
            frames.append(Frame(f"{bond.id}/{camera}", image, pixel_um, fibres, legal))
    return frames


PRESETS: dict[str, PreprocessConfig] = {
    "paper": PreprocessConfig(),
    "ignore-small": PreprocessConfig(variant="ignore-small"),
    "ignore-small-pure": PreprocessConfig(variant="ignore-small", arm_um=1e9),
    "paper-margin5": PreprocessConfig(margin_dn=5),
    "paper-W70": PreprocessConfig(W_um=70.0),
    "paper-angle": PreprocessConfig(gap_rule="angle"),
}


def main() -> int:
    parser = argparse.ArgumentParser(
        description="Benchmark the reconstruction stages on full-resolution frames.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("--dataset", type=Path, default=None, help="dataset folder to read")
    parser.add_argument("--n", type=int, default=6, help="drawn frames without --dataset")
    parser.add_argument("--seed", type=int, default=2024, help="seed of the drawn frames")
    parser.add_argument("--scale", type=float, default=1.0, help="scale of the drawn frames")
    parser.add_argument(
        "--variants", default="paper", help=f"comma-separated presets of: {', '.join(PRESETS)}"
    )
    parser.add_argument("--skip-literal", action="store_true", help="leave out the literal loop")
    parser.add_argument("--quiet", action="store_true", help="print the summaries only")
    parser.add_argument("--json", type=Path, default=None, help="also write the rows here")
    args = parser.parse_args()
    frames = (
        dataset_frames(args.dataset)
        if args.dataset
        else drawn_frames(args.n, args.seed, args.scale)
    )
    # The first flood in a process loads numba's cache (or compiles): time it apart.
    t0 = time.perf_counter()
    threshold_fast(frames[0].image)
    cold_s = time.perf_counter() - t0
    stages = [s for s in IMAGE_STAGES if not (args.skip_literal and s is stage_threshold)]
    report: dict[str, Any] = {"first_flood_in_process_s": cold_s}
    for name in args.variants.split(","):
        config = PRESETS[name]
        for frame in frames:
            frame.row = {"image": frame.name}
            for stage in stages:
                frame.row.update(stage(frame, config))
        pairs = []
        if PAIR_STAGES and args.dataset:
            for c1, c2 in zip(frames[::2], frames[1::2], strict=True):
                row: dict[str, Any] = {"pair": c1.name.split("/")[0]}
                for stage in PAIR_STAGES:
                    row.update(stage(c1, c2, config))
                pairs.append(row)
        if not args.quiet:
            _print_table([f.row for f in frames])
            if pairs:
                _print_table(pairs)
        summary = _summary([f.row for f in frames])
        print(name, json.dumps(summary))
        report[name] = {"summary": summary, "images": [f.row for f in frames], "pairs": pairs}
    report["max_rss_MB"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    report["image_size"] = list(frames[0].image.shape[::-1])
    print(json.dumps({k: report[k] for k in ("first_flood_in_process_s", "max_rss_MB")}))
    if args.json:
        write_json(args.json, report)
    return 0


def _summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {"images": len(rows)}
    for key in ("literal_s", "fast_s", "speedup", "skel+graph_s", "analyse_s", "peak_MB"):
        values = [r[key] for r in rows if key in r]
        if values:
            out[f"median_{key}"] = round(statistics.median(values), 4)
            out[f"max_{key}"] = round(max(values), 4)
    if any("speedup" in r for r in rows):
        out["min_speedup"] = round(min(r["speedup"] for r in rows), 1)
        walked = [r["speedup"] for r in rows if r["levels"] >= 50]
        out["min_speedup_levels_ge_50"] = round(min(walked), 1) if walked else None
        out["all_same"] = all(r["same"] for r in rows)
    agree = [r["agree"] for r in rows if "agree" in r]
    if agree:
        out["agreement"] = round(float(np.mean(agree)), 3)
    errors = [r["err_px"] for r in rows if "err_px" in r]
    if errors:
        out["median_err_px"] = round(float(np.median(errors)), 3)
        out["p90_err_px"] = round(float(np.percentile(errors, 90)), 3)
        ends = [r["end_px"] for r in rows if "end_px" in r]
        out["median_end_px"] = round(float(np.median(ends)), 2)
        out["p90_end_px"] = round(float(np.percentile(ends, 90)), 2)
    return out


def _dense(polyline: np.ndarray, step_px: float = 0.5) -> np.ndarray:
    """Resample a polyline (K, 2) at ``step_px`` so nearest-vertex distances are to the line."""
    seg = np.linalg.norm(np.diff(polyline, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.arange(0.0, arc[-1] + step_px, step_px).clip(max=arc[-1])
    return np.c_[np.interp(s, arc, polyline[:, 0]), np.interp(s, arc, polyline[:, 1])]


def _print_table(rows: list[dict[str, Any]]) -> None:
    keys = list(rows[0])
    cells = [[_fmt(r.get(k, "")) for k in keys] for r in rows]
    widths = [max(len(k), *(len(c[i]) for c in cells)) for i, k in enumerate(keys)]
    print("  ".join(k.rjust(w) for k, w in zip(keys, widths, strict=True)))
    for c in cells:
        print("  ".join(v.rjust(w) for v, w in zip(c, widths, strict=True)))


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.1f}" if value >= 10 else f"{value:.3f}"
    return str(value)


if __name__ == "__main__":
    raise SystemExit(main())
