"""Score detection results against a dataset's ground truth: legality, coverage, 3D accuracy.

Usage: ``python scripts/eval_recon.py DATASET RESULTS [--json OUT.json]`` where RESULTS holds
``<id>.json`` per bond (``python -m workbench detect --dataset DATASET --out RESULTS``).

Per bond with truth: legal agreement (result ``legal`` == truth ``legal``; a missing or error
result counts as illegal). For bonds legal in both: the symmetric mean distance of each
reconstructed fibre to its true centreline (the mean of the two one-sided mean distances, the
polylines sampled every 0.5 µm; the A/B naming is matched to the truth by the cheaper of the
two assignments), averaged over the two fibres, and the bond point error. Coverage is the share
of truly legal bonds with both fibres reconstructed.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from scipy.spatial import KDTree

from recon.dataset import read_dataset
from recon.errors import InputError
from recon.reconstruct import resample
from recon.truth import read_truth
from workbench.result import DetectResult, read_result


def symmetric_mean_distance_um(a_um: np.ndarray, b_um: np.ndarray) -> float:
    """Mean of the two one-sided mean distances between polylines (sampled every 0.5 µm)."""
    a = resample(a_um, 0.5)
    b = resample(b_um, 0.5)
    ab = np.asarray(KDTree(b).query(a)[0])
    ba = np.asarray(KDTree(a).query(b)[0])
    return 0.5 * (float(ab.mean()) + float(ba.mean()))


def score_bond(result: DetectResult, true_a: np.ndarray, true_b: np.ndarray) -> tuple[float, ...]:
    """(fibre distance µm, distance of A, of B, ...) for the better of the two namings."""
    if result.fibers_um is None:
        raise ValueError("result has no fibres")
    rec_a, rec_b = result.fibers_um["A"], result.fibers_um["B"]
    straight = (
        symmetric_mean_distance_um(rec_a, true_a),
        symmetric_mean_distance_um(rec_b, true_b),
    )
    crossed = (symmetric_mean_distance_um(rec_a, true_b), symmetric_mean_distance_um(rec_b, true_a))
    best = min(straight, crossed, key=sum)
    return (float(np.mean(best)), *best)


def evaluate(dataset_path: Path, results_dir: Path) -> dict:
    """Score every bond of the dataset that has a truth file; return the summary and rows."""
    dataset = read_dataset(dataset_path)
    rows = []
    for entry in dataset.bonds:
        if entry.truth is None:
            continue
        truth = read_truth(entry.truth)
        row: dict = {"id": entry.id, "case": truth.case, "truth_legal": truth.legal}
        path = results_dir / f"{entry.id}.json"
        try:
            result = read_result(path)
        except InputError as exc:
            row.update(legal=False, reason=None, error=str(exc))
            rows.append(row)
            continue
        if result.frame != truth.frame:
            raise InputError(path, f"result frame {result.frame} is not the truth's {truth.frame}")
        row.update(legal=result.legal, reason=result.reason, seconds=result.timing_s["total"])
        if truth.legal and result.legal and result.fibers_um is not None:
            dist, da, db = score_bond(
                result, truth.fibers["A"].centerline_um, truth.fibers["B"].centerline_um
            )
            row.update(fiber_dist_um=dist, fiber_a_um=da, fiber_b_um=db)
            if result.bond_point_um is not None:
                row["bond_point_err_um"] = float(
                    np.linalg.norm(result.bond_point_um - truth.bond_point_um)
                )
        rows.append(row)
    n = len(rows)
    agree = sum(r["legal"] == r["truth_legal"] for r in rows)
    legal_truth = [r for r in rows if r["truth_legal"]]
    covered = [r for r in legal_truth if "fiber_dist_um" in r]
    dist = np.array([r["fiber_dist_um"] for r in covered])
    bond = np.array([r["bond_point_err_um"] for r in covered if "bond_point_err_um" in r])
    secs = np.array([r["seconds"] for r in rows if "seconds" in r])

    def q(values: np.ndarray, p: float) -> float | None:
        return float(np.percentile(values, p)) if values.size else None

    summary = {
        "bonds": n,
        "legal_agreement": agree / n if n else None,
        "false_legal": sum(r["legal"] and not r["truth_legal"] for r in rows),
        "false_illegal": sum(r["truth_legal"] and not r["legal"] for r in rows),
        "coverage": len(covered) / len(legal_truth) if legal_truth else None,
        "fiber_dist_um_median": q(dist, 50),
        "fiber_dist_um_p90": q(dist, 90),
        "bond_point_err_um_median": q(bond, 50),
        "bond_point_err_um_p90": q(bond, 90),
        "seconds_median": q(secs, 50),
        "seconds_max": q(secs, 100),
    }
    return {"dataset": str(dataset_path), "results": str(results_dir), "summary": summary,
            "bonds": rows}  # fmt: skip


def _table(report: dict) -> str:
    lines = [f"{'id':8} {'case':12} {'truth':>5} {'got':>5} {'reason':16} {'dist':>6} "
             f"{'A':>6} {'B':>6} {'bond':>6}"]  # fmt: skip
    for r in report["bonds"]:

        def f(key: str, row: dict = r) -> str:
            return f"{row[key]:6.1f}" if key in row else f"{'-':>6}"

        lines.append(
            f"{r['id']:8} {r['case'] or '-':12} {r['truth_legal']!s:>5} {r['legal']!s:>5} "
            f"{(r.get('reason') or ('error' if r.get('error') else '-')):16} "
            f"{f('fiber_dist_um')} {f('fiber_a_um')} {f('fiber_b_um')} {f('bond_point_err_um')}"
        )
    lines.append("")
    for key, value in report["summary"].items():
        lines.append(f"{key:26} {value if not isinstance(value, float) else round(value, 3)}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Print the table and summary; write the JSON report if asked."""
    parser = argparse.ArgumentParser(description="Score detection results against ground truth.")
    parser.add_argument("dataset", help="dataset folder or its dataset.json")
    parser.add_argument("results", help="folder of <id>.json results")
    parser.add_argument("--json", default=None, help="write the report as JSON here")
    args = parser.parse_args(argv)
    dataset = Path(args.dataset)
    if dataset.is_dir():
        dataset = dataset / "dataset.json"
    try:
        report = evaluate(dataset, Path(args.results))
    except InputError as exc:
        print(f"eval_recon: error: {exc}", file=sys.stderr)
        return 1
    print(_table(report))
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
