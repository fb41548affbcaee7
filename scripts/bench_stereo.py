"""Time the stereo stages (pairing, correspondences, triangulation) and the whole pair.

Usage, from the repository root::

    NUMBA_CACHE_DIR=.numba_cache .venv/bin/python -m scripts.bench_stereo DATASET [--json OUT]

For every bond of the dataset: both views' analysis (``preprocess``), `pair_fibers` (``pair``),
`match_fibers` (``correspond``), `reconstruct_fibers` (``reconstruct``) and `detect_bond` end to
end (``total``, a second full run), in seconds. `stereo_stage` makes the same timings a pair
stage for ``scripts/bench_recon.py`` (its ``PAIR_STAGES``), given the calibration.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from recon.analyse import ImageAnalysis, PreprocessConfig, analyse_image
from recon.calib import Calibration, read_calib
from recon.correspond import match_fibers
from recon.dataset import read_dataset
from recon.detect import DetectConfig, detect_bond
from recon.images import read_image
from recon.pairing import pair_fibers
from recon.reconstruct import reconstruct_fibers


def time_stereo(
    a1: ImageAnalysis, a2: ImageAnalysis, calib: Calibration, config: DetectConfig
) -> dict[str, Any]:
    """Seconds of pairing, correspondences and triangulation for two legal analyses."""
    row: dict[str, Any] = {}
    if a1.bond is None or a2.bond is None:
        return {"stereo": "illegal view"}
    P1, P2 = calib.camera_pair(config.frame)
    pixel_um = calib.pixel_size_um(config.frame)
    t0 = time.perf_counter()
    pairing = pair_fibers(a1.bond, a2.bond, calib.t_c_px, config.pairing, pixel_size_um=pixel_um)
    row["pair_s"] = time.perf_counter() - t0
    if pairing.fibers_c2_px is None:
        return {**row, "stereo": "pairing"}
    t0 = time.perf_counter()
    corr = match_fibers(a1.bond.fibers_px, pairing.fibers_c2_px, P1, P2, config.correspond,
                        pixel_size_um=pixel_um, t_c_px=calib.t_c_px)  # fmt: skip
    row["correspond_s"] = time.perf_counter() - t0
    if corr[0] is None or corr[1] is None:
        return {**row, "stereo": "correspondence"}
    t0 = time.perf_counter()
    reconstruct_fibers(corr[0], corr[1], P1, P2, config.reconstruct, frame=config.frame,
                       pixel_size_um=pixel_um)  # fmt: skip
    row["reconstruct_s"] = time.perf_counter() - t0
    return {**row, "stereo": "ok"}


def stereo_stage(calib: Calibration, config: DetectConfig | None = None) -> Callable[..., dict]:
    """A ``bench_recon`` pair stage: ``stage(c1_frame, c2_frame, preprocess) -> columns``."""
    config = config or DetectConfig()

    def stage(c1: Any, c2: Any, _preprocess: PreprocessConfig) -> dict[str, Any]:
        if c1.analysis is None or c2.analysis is None:
            return {"stereo": "not analysed"}
        return time_stereo(c1.analysis, c2.analysis, calib, config)

    return stage


def main() -> int:
    """Print one row per bond and the medians; write the rows as JSON if asked."""
    parser = argparse.ArgumentParser(description="Time the stereo stages per bond.")
    parser.add_argument("dataset", type=Path, help="dataset folder")
    parser.add_argument("--json", type=Path, default=None, help="write the rows here")
    args = parser.parse_args()
    dataset = read_dataset(args.dataset / "dataset.json")
    calib = read_calib(dataset.calib)
    config, preprocess = DetectConfig(), PreprocessConfig()
    pixel_um = calib.pixel_size_um(config.frame)
    rows = []
    for bond in dataset.bonds:
        images = [read_image(bond.images[c], size=calib.image_size) for c in ("C1", "C2")]
        t0 = time.perf_counter()
        views = [analyse_image(im, preprocess, pixel_size_um=pixel_um) for im in images]
        row: dict[str, Any] = {"bond": bond.id, "preprocess_s": time.perf_counter() - t0}
        row.update(time_stereo(views[0], views[1], calib, config))
        t0 = time.perf_counter()
        detect_bond(images[0], images[1], calib, config, preprocess)
        row["total_s"] = time.perf_counter() - t0
        rows.append(row)
        print(" ".join(f"{k}={v:.3f}" if isinstance(v, float) else f"{k}={v}"
                       for k, v in row.items()))  # fmt: skip
    keys = ("preprocess_s", "pair_s", "correspond_s", "reconstruct_s", "total_s")
    medians = {}
    for key in keys:
        values = [r[key] for r in rows if key in r]
        if values:
            medians[key] = {"median": statistics.median(values), "max": max(values),
                            "n": len(values)}  # fmt: skip
    print(json.dumps(medians, indent=1))
    if args.json:
        args.json.write_text(json.dumps({"rows": rows, "summary": medians}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
