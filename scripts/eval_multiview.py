"""Multi-view cross-check of a dataset with sweeps and truth: accuracy and time per sweep.

Usage: ``python -m scripts.eval_multiview DATASET RESULTS --out DIR`` where RESULTS holds the
stereo ``<id>.json`` of every bond (``python -m workbench detect --dataset DATASET --out
RESULTS``) and every bond has a ``sweep`` with truth (``synth --sweep K``). Runs
``crosscheck`` per bond into ``DIR/<id>/`` and prints, per bond, the median distance of the
stereo and of the multi-view centrelines to the true ones, the true bond height and the error
of each reconstruction's, ``suspect``, and the wall and CPU seconds of the sweep's
reconstruction (read, skeletons, tracks, triangulation, bundle adjustment, outputs); then the
medians over the set beside the targets. Bond heights are measured as the study measures them
(`workbench.study.morphology.bond_morphology`).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from recon.errors import InputError
from recon.io.config import config_from_toml
from recon.io.dataset import read_dataset
from recon.io.jsonfile import write_json
from recon.io.truth import read_truth
from recon.multiview.reconstruct import MultiviewConfig
from recon.params import PreprocessConfig
from workbench.crosscheck import crosscheck_stage
from workbench.study.morphology import bond_morphology

TARGET_CENTRELINE_UM = 1.2
TARGET_HEIGHT_UM = 2.0


def main(argv: list[str] | None = None) -> int:
    """Cross-check every bond with a sweep; print the table and the medians."""
    parser = argparse.ArgumentParser(description="Multi-view vs stereo accuracy on a dataset.")
    parser.add_argument("dataset", type=Path, help="dataset folder or its dataset.json")
    parser.add_argument("results", type=Path, help="folder of the stereo <id>.json results")
    parser.add_argument("--out", type=Path, required=True, help="folder for the cross-checks")
    parser.add_argument("--json", type=Path, default=None, help="write the rows as JSON here")
    parser.add_argument("--config", default=None, help="TOML file with a [multiview] table")
    args = parser.parse_args(argv)
    config = config_from_toml(MultiviewConfig, args.config, section="multiview")
    dataset = args.dataset / "dataset.json" if args.dataset.is_dir() else args.dataset
    rows = []
    print(
        f"{'bond':8} {'stereo µm':>9} {'multi µm':>9} {'h true':>7} {'h stereo':>9} "
        f"{'h multi':>8} {'suspect':>7} {'wall s':>7} {'cpu s':>6}"
    )
    for entry in read_dataset(dataset).bonds:
        if entry.sweep is None or entry.truth is None:
            continue
        stereo = args.results / f"{entry.id}.json"
        wall, cpu = time.perf_counter(), time.process_time()
        try:
            _, check = crosscheck_stage(
                entry.sweep, stereo, args.out / entry.id,
                preprocess=PreprocessConfig(), config=config,
            )  # fmt: skip
        except InputError as exc:
            print(f"{entry.id:8} failed: {exc}")
            rows.append({"id": entry.id, "error": str(exc)})
            continue
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        truth = read_truth(entry.truth)
        true_height = bond_morphology(
            truth.fibers["A"].centerline_um, truth.fibers["B"].centerline_um, truth.bond_point_um
        ).bond_height_um
        row = {
            "id": entry.id,
            "stereo_vs_truth_median_um": check.stereo_vs_truth_median_um,
            "multiview_vs_truth_median_um": check.multiview_vs_truth_median_um,
            "bond_height_true_um": true_height,
            "bond_height_stereo_err_um": abs(check.bond_height_stereo_um - true_height),
            "bond_height_multiview_err_um": abs(check.bond_height_multiview_um - true_height),
            "suspect": check.suspect,
            "wall_s": wall,
            "cpu_s": cpu,
        }
        rows.append(row)
        print(
            f"{entry.id:8} {row['stereo_vs_truth_median_um']:9.2f} "
            f"{row['multiview_vs_truth_median_um']:9.2f} {true_height:7.1f} "
            f"{row['bond_height_stereo_err_um']:9.1f} {row['bond_height_multiview_err_um']:8.1f} "
            f"{check.suspect!s:>7} {wall:7.1f} {cpu:6.1f}",
            flush=True,
        )
    done = [r for r in rows if "error" not in r]
    if not done:
        print("no bond was cross-checked", file=sys.stderr)
        return 1

    def median(key: str) -> float:
        return float(np.median([r[key] for r in done]))

    for label, stereo_key, multi_key, target in (
        ("centreline median µm", "stereo_vs_truth_median_um", "multiview_vs_truth_median_um",
         TARGET_CENTRELINE_UM),
        ("bond height |err| median µm", "bond_height_stereo_err_um",
         "bond_height_multiview_err_um", TARGET_HEIGHT_UM),
    ):  # fmt: skip
        s, m = median(stereo_key), median(multi_key)
        verdict = "met" if m <= target and m < s else "NOT met"
        print(f"{label}: stereo {s:.2f}, multi-view {m:.2f} (target <= {target}, "
              f"and better than stereo: {verdict})")  # fmt: skip
    print(
        f"per sweep: wall {median('wall_s'):.1f} s median "
        f"(max {max(r['wall_s'] for r in done):.1f}), CPU {median('cpu_s'):.1f} s median; "
        f"{len(done)} of {len(rows)} bonds"
    )
    if args.json is not None:
        write_json(args.json, {"rows": rows})
    return 0 if len(done) == len(rows) else 1


if __name__ == "__main__":
    sys.exit(main())
