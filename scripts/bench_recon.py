"""Benchmark the reconstruction stages on full-resolution frames; print a table, write JSON.

Run from the repository root (it imports the test-image generator from ``tests``)::

    NUMBA_CACHE_DIR=.numba_cache .venv/bin/python -m scripts.bench_recon [--dataset DIR]
        [--n 6] [--seed 2024] [--scale 1.0] [--json bench.json]

Without ``--dataset`` it draws ``--n`` legal bonds with ``tests/recon/_images.py``; with it,
it reads every C1 and C2 image of a ``dataset.json`` (FORMATS.md) and takes the pixel size from
its calibration. Each stage in `IMAGE_STAGES` is timed on every image and adds its columns to
the image's row; stages that work on a stereo pair can be added to `PAIR_STAGES` (they get
both views' analyses) and their columns join the pair's row.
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

import cv2
import numpy as np

from recon.analyse import ImageAnalysis, PreprocessConfig, analyse_image
from recon.calib import read_calib
from recon.jsonio import load_json, write_json
from recon.preprocess import threshold_fast, threshold_literal


@dataclass
class Frame:
    """One image to benchmark, and what the stages found on it."""

    name: str
    image: np.ndarray  # (H, W) uint8
    pixel_size_um: float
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


IMAGE_STAGES: list[ImageStage] = [stage_threshold, stage_analyse]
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
        frames.append(Frame(f"drawn{k:02d}", drawn.image, drawn.pixel_size_um))
    return frames


def dataset_frames(folder: Path) -> list[Frame]:
    """Every C1 and C2 image of a dataset, in pairs (C1 then C2)."""
    doc = load_json(folder / "dataset.json")
    pixel_um = read_calib(folder / doc["calib"]).pixel_size_um()
    frames = []
    for bond in doc["bonds"]:
        for camera in ("C1", "C2"):
            path = folder / bond["images"][camera]
            image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
            if image is None or image.ndim != 2 or image.dtype != np.uint8:
                raise SystemExit(f"bench_recon: {path}: not an 8-bit greyscale image")
            frames.append(Frame(f"{bond['id']}/{camera}", image, pixel_um))
    return frames


def main() -> int:
    parser = argparse.ArgumentParser(
        description="Benchmark the reconstruction stages on full-resolution frames.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("--dataset", type=Path, default=None, help="dataset folder to read")
    parser.add_argument("--n", type=int, default=6, help="drawn frames without --dataset")
    parser.add_argument("--seed", type=int, default=2024, help="seed of the drawn frames")
    parser.add_argument("--scale", type=float, default=1.0, help="scale of the drawn frames")
    parser.add_argument("--variant", default="paper", help="threshold counting rule")
    parser.add_argument("--json", type=Path, default=None, help="also write the rows here")
    args = parser.parse_args()
    config = PreprocessConfig(variant=args.variant)
    frames = (
        dataset_frames(args.dataset)
        if args.dataset
        else drawn_frames(args.n, args.seed, args.scale)
    )
    # The first flood in a process loads numba's cache (or compiles): time it apart.
    t0 = time.perf_counter()
    threshold_fast(frames[0].image)
    cold_s = time.perf_counter() - t0
    for frame in frames:
        frame.row = {"image": frame.name}
        for stage in IMAGE_STAGES:
            frame.row.update(stage(frame, config))
    pairs = []
    if PAIR_STAGES and args.dataset:
        for c1, c2 in zip(frames[::2], frames[1::2], strict=True):
            row: dict[str, Any] = {"pair": c1.name.split("/")[0]}
            for stage in PAIR_STAGES:
                row.update(stage(c1, c2, config))
            pairs.append(row)
    _print_table([f.row for f in frames])
    if pairs:
        _print_table(pairs)
    summary = {
        "first_flood_in_process_s": cold_s,
        "max_rss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "image_size": list(frames[0].image.shape[::-1]),
    }
    for key in ("literal_s", "fast_s", "speedup", "skel+graph_s", "analyse_s", "peak_MB"):
        values = [f.row[key] for f in frames if key in f.row]
        summary[f"median_{key}"] = statistics.median(values)
        summary[f"max_{key}"] = max(values)
    walked = [f.row for f in frames if f.row["levels"] >= 50]
    if walked:
        summary["min_speedup_levels_ge_50"] = min(r["speedup"] for r in walked)
    summary["min_speedup"] = min(f.row["speedup"] for f in frames)
    summary["all_same"] = all(f.row["same"] for f in frames)
    print(json.dumps(summary, indent=1))
    if args.json:
        write_json(args.json, {"images": [f.row for f in frames], "pairs": pairs, **summary})
    return 0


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
