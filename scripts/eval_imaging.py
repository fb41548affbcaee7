"""Robustness of detection to imaging degradations: one generated set per degradation, scored.

Usage::

    PYTHONPATH=. .venv/bin/python scripts/eval_imaging.py OUT [--n 40] [--seed 7700]
        [--rows clean,dim,...] [--modes paper,auto] [--scale 1.0] [--markdown]

For every row (a set of `SynthConfig` degradations, `ROWS`) a dataset of ``--n`` bonds in the
default case mix is generated into ``OUT/<row>/data`` from seed ``--seed`` (every row has the
same bonds, so a row's difference from ``clean`` is the imaging's; an existing set of the same
settings is reused), detected with each preprocessing mode (``paper``: T = 30 DN, no
background, no smoothing, as Sec. III.A; ``auto``: the defaults, background grid and
T = "auto"; ``auto-half``: the same keeping the level halfway from T to the highest
one-object one; ``auto-no-defects``: the defaults without the sensor-defect correction,
`recon.defects`) into ``OUT/<row>/<mode>``, and scored against the truth (`workbench.evaluate`).
Columns: legal agreement, share of truly legal bonds reconstructed, median centreline distance
(µm), grasp validity on the true centrelines, and the end-point error (µm, 3D): for every true
fibre end of a reconstructed legal bond, the distance to the nearest reconstructed fibre end
(median and 90th percentile). The rows whose name starts with ``beyond-`` push each
degradation past the strength the defaults were chosen on. Prints one table per run
(``--markdown`` for docs/benchmarks.md) and writes ``OUT/imaging.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from grasp.params import GraspParams
from recon.io.dataset import read_dataset
from recon.io.jsonfile import write_json
from recon.io.result import read_result
from recon.io.truth import read_truth
from recon.params import DetectConfig, PreprocessConfig
from workbench.detect_stage import detect_dataset
from workbench.evaluate import evaluate_results
from workbench.synth.bond import SynthConfig
from workbench.synth.dataset import synth_dataset

PX_UM = 6000.0 / 2452  # full-resolution pixel on the sample plane, for blur given in px

# Each degradation alone at the strength of the table, then all together; the
# "beyond-" rows are stronger than anything the background and threshold defaults were set on.
ROWS: dict[str, dict[str, Any]] = {
    "clean": {},
    "vignetting": {"vignetting": 0.3, "corner_background_dn": 5.0},
    "dim": {"fiber_brightness": 0.6},
    "gradient": {"gradient_dn": 30.0, "corner_background_dn": 20.0, "vignetting": 0.3},
    "blur-noise": {
        "fiber_brightness": 0.8,
        "blur_min_um": 2.0 * PX_UM,
        "blur_max_um": 2.0 * PX_UM,
        "read_noise_min_dn": 5.0,
        "read_noise_max_dn": 5.0,
    },
    "hot-pixels": {"hot_pixel_fraction": 2e-4},
    "saturated": {"saturated_spots": 12},
    "all": {
        "vignetting": 0.3,
        "corner_background_dn": 20.0,
        "gradient_dn": 30.0,
        "fiber_brightness": 0.6,
        "blur_min_um": 2.0 * PX_UM,
        "blur_max_um": 2.0 * PX_UM,
        "read_noise_min_dn": 5.0,
        "read_noise_max_dn": 5.0,
        "hot_pixel_fraction": 2e-4,
        "saturated_spots": 12,
    },
    "beyond-gradient": {"gradient_dn": 70.0, "corner_background_dn": 40.0, "vignetting": 0.5},
    "beyond-dim": {"fiber_brightness": 0.4},
    "beyond-blur-noise": {
        "fiber_brightness": 0.6,
        "blur_min_um": 3.0 * PX_UM,
        "blur_max_um": 3.0 * PX_UM,
        "read_noise_min_dn": 8.0,
        "read_noise_max_dn": 8.0,
    },
    "beyond-all": {
        "vignetting": 0.5,
        "corner_background_dn": 40.0,
        "gradient_dn": 60.0,
        "fiber_brightness": 0.5,
        "blur_min_um": 2.5 * PX_UM,
        "blur_max_um": 2.5 * PX_UM,
        "read_noise_min_dn": 6.0,
        "read_noise_max_dn": 6.0,
        "hot_pixel_fraction": 5e-4,
        "saturated_spots": 30,
    },
}

MODES: dict[str, PreprocessConfig] = {
    "paper": PreprocessConfig(T=30, background="none", defects_k_sigma=0.0, denoise_um=0.0),
    "auto": PreprocessConfig(),
    "auto-half": PreprocessConfig(level_fraction=0.5),
    "auto-no-defects": PreprocessConfig(defects_k_sigma=0.0),
}


def end_errors_um(dataset: Path, results: Path) -> list[float]:
    """Distance from every true fibre end to the nearest reconstructed end, legal bonds (µm)."""
    out: list[float] = []
    for entry in read_dataset(dataset).bonds:
        path = results / f"{entry.id}.json"
        if entry.truth is None or not path.is_file():
            continue
        truth = read_truth(entry.truth)
        result = read_result(path)
        if not (truth.legal and result.legal and result.fibers_um is not None):
            continue
        found = np.array([f[[0, -1]] for f in result.fibers_um.values()]).reshape(-1, 3)
        for name in ("A", "B"):
            for end in truth.fibers[name].centerline_um[[0, -1]]:
                out.append(float(np.min(np.linalg.norm(found - end, axis=1))))
    return out


def run_row(
    out: Path, name: str, *, n: int, seed: int, scale: float, modes: list[str]
) -> dict[str, Any]:
    """Generate (or reuse) one row's dataset, detect it in every mode, score it."""
    folder = out / name
    data = folder / "data"
    settings = {"n": n, "seed": seed, "scale": scale, "config": ROWS[name]}
    stamp = folder / "settings.json"
    if not (stamp.is_file() and json.loads(stamp.read_text()) == settings):
        synth_dataset(data, n=n, seed=seed, scale=scale, config=SynthConfig(**ROWS[name]))
        write_json(stamp, settings)
    row: dict[str, Any] = {"row": name, "settings": settings}
    for mode in modes:
        results = folder / mode
        start = time.perf_counter()
        detect_dataset(
            data / "dataset.json",
            results,
            config=DetectConfig(),
            preprocess=MODES[mode],
            grasp=GraspParams(),
        )
        seconds = time.perf_counter() - start
        summary = evaluate_results(data / "dataset.json", results)["summary"]
        ends = np.array(end_errors_um(data / "dataset.json", results))
        row[mode] = {
            "bonds": summary["bonds"],
            "legal_agreement": summary["legal_agreement"],
            "coverage": summary["coverage"],
            "fiber_dist_um_median": summary["fiber_dist_um_median"],
            "grasp_validity": summary["grasp_validity"],
            "end_err_um_median": float(np.median(ends)) if ends.size else None,
            "end_err_um_p90": float(np.percentile(ends, 90)) if ends.size else None,
            "seconds": seconds,
        }
    return row


def format_table(rows: list[dict[str, Any]], modes: list[str], *, markdown: bool) -> str:
    """One line per row and mode."""
    head = [
        "imaging",
        "mode",
        "bonds",
        "legal agreement",
        "legal bonds reconstructed",
        "centreline median µm",
        "grasp validity",
        "end error median µm",
        "end error p90 µm",
    ]

    def fmt(value: Any, digits: int) -> str:
        return "-" if value is None else f"{value:.{digits}f}"

    lines = []
    if markdown:
        lines += ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    else:
        lines.append("  ".join(head))
    for row in rows:
        for mode in modes:
            r = row[mode]
            cells = [
                row["row"],
                mode,
                str(r["bonds"]),
                fmt(r["legal_agreement"], 3),
                fmt(r["coverage"], 3),
                fmt(r["fiber_dist_um_median"], 2),
                fmt(r["grasp_validity"], 3),
                fmt(r["end_err_um_median"], 1),
                fmt(r["end_err_um_p90"], 1),
            ]
            lines.append("| " + " | ".join(cells) + " |" if markdown else "  ".join(cells))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run the rows, print the table, write OUT/imaging.json."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("out", help="folder for the generated sets, results and imaging.json")
    parser.add_argument("--n", type=int, default=40, help="bonds per row")
    parser.add_argument("--seed", type=int, default=7700, help="seed of every row's bonds")
    parser.add_argument("--scale", type=float, default=1.0, help="image size factor")
    parser.add_argument("--rows", default=",".join(ROWS), help="comma-separated rows")
    parser.add_argument("--modes", default="paper,auto", help="comma-separated modes")
    parser.add_argument("--markdown", action="store_true", help="print a markdown table")
    args = parser.parse_args(argv)
    names = [r for r in args.rows.split(",") if r]
    modes = [m for m in args.modes.split(",") if m]
    unknown = [r for r in names if r not in ROWS] + [m for m in modes if m not in MODES]
    if unknown:
        print(f"eval_imaging: error: unknown rows or modes: {unknown}", file=sys.stderr)
        return 2
    out = Path(args.out)
    rows = []
    for name in names:
        rows.append(run_row(out, name, n=args.n, seed=args.seed, scale=args.scale, modes=modes))
        print(format_table(rows[-1:], modes, markdown=False), flush=True)
        write_json(out / "imaging.json", {"rows": rows})
    print()
    print(format_table(rows, modes, markdown=args.markdown))
    return 0


if __name__ == "__main__":
    sys.exit(main())
