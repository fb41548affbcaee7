"""Legal agreement of the branch-point rules (gap_rule) on a dataset with ground truth.

Only the per-view analysis runs (`recon.analyse.analyse_image`: threshold, skeleton, legality;
no correspondence or 3D), once per view; the other rules re-sort the same skeleton graph
(`recon.branches.sort_branches`, which is all the rule changes); a bond is legal when both views
are. Reported
per rule: agreement with the truth's ``legal``, truly legal bonds accepted by crossing angle
(the angle between the true centrelines at the bond point, in xy), and illegal bonds rejected
by case.

    PYTHONPATH=. .venv/bin/python scripts/eval_legality.py DATASET --rules width paper angle
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from recon.analyse import ImageAnalysis, analyse_image
from recon.branches import sort_branches
from recon.io.calib import read_calib
from recon.io.dataset import read_dataset
from recon.io.images import read_image
from recon.io.truth import Truth, read_truth
from recon.params import PreprocessConfig

BINS_DEG = (20, 30, 40, 60, 90)


def crossing_angle_deg(truth: Truth) -> float:
    """Acute xy angle between fibres A and B near the true bond point (over ±100 µm)."""
    directions = []
    for name in ("A", "B"):
        line = truth.fibers[name].centerline_um
        near = line[np.linalg.norm(line - truth.bond_point_um, axis=1) <= 100.0]
        if len(near) < 2:
            near = line
        d = near[-1, :2] - near[0, :2]
        directions.append(d / np.linalg.norm(d))
    cos = abs(float(directions[0] @ directions[1]))
    return float(np.rad2deg(np.arccos(min(cos, 1.0))))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("dataset", help="dataset folder or its dataset.json")
    parser.add_argument("--rules", nargs="+", default=["width", "paper", "angle"])
    parser.add_argument("--json", default=None, help="write the rows as JSON here")
    parser.add_argument("--bonds", default=None, help="a slice START:STOP of the bonds only")
    parser.add_argument(
        "--rows-in", nargs="+", default=None, help="tabulate these JSON row files; analyse nothing"
    )
    args = parser.parse_args(argv)
    path = Path(args.dataset)
    dataset = read_dataset(path / "dataset.json" if path.is_dir() else path)
    if args.rows_in:
        rows = [r for name in args.rows_in for r in json.loads(Path(name).read_text("utf-8"))]
    else:
        start, _, stop = (args.bonds or ":").partition(":")
        chosen = dataset.bonds[int(start or 0) : int(stop) if stop else None]
        rows = _analyse_rows(chosen, read_calib(dataset.calib), args.rules)
    _report(rows, args.rules, dataset.name)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1), encoding="utf-8")
    return 0


def _analyse_rows(bonds, calib, rules) -> list[dict]:
    """Each bond's truth and, per rule, the first view's illegal reason (None: legal)."""
    pixel_um = calib.pixel_size_um()
    rows = []
    for n, entry in enumerate(bonds):
        if entry.truth is None:
            continue
        truth = read_truth(entry.truth)
        images = [read_image(entry.images[c], size=calib.image_size) for c in ("C1", "C2")]
        row = {"id": entry.id, "case": truth.case, "legal": truth.legal}
        if truth.legal:
            row["angle_deg"] = crossing_angle_deg(truth)
        first = replace(PreprocessConfig(), gap_rule=rules[0])
        views = [analyse_image(i, first, pixel_size_um=pixel_um) for i in images]
        for rule in rules:
            config = replace(first, gap_rule=rule)
            reasons = [_reason(view, config, pixel_um) for view in views]
            row[rule] = next((r for r in reasons if r is not None), None)
        rows.append(row)
        print(f"{n + 1}/{len(bonds)} {entry.id}", file=sys.stderr, flush=True)
    return rows


def _reason(view: ImageAnalysis, config: PreprocessConfig, pixel_um: float) -> str | None:
    """The view's illegal reason under ``config``'s gap rule (None: legal), as analyse_image."""
    if view.graph is None:
        return view.reason
    reason, _ = sort_branches(
        view.graph,
        max_width_px=config.W_um / pixel_um,
        direction_px=config.direction_um / pixel_um,
        gap_rule=config.gap_rule,
        binary=view.binary,
        corner_fill_px=config.corner_fill_um / pixel_um,
    )
    return reason


def _report(rows: list[dict], rules: list[str], name: str) -> None:
    legal = [r for r in rows if r["legal"]]
    illegal = [r for r in rows if not r["legal"]]
    cases = sorted({str(r["case"]) for r in illegal})
    print(f"{len(rows)} bonds: {len(legal)} legal, {len(illegal)} illegal; {name}")
    bins = list(itertools.pairwise(BINS_DEG))
    head = ["rule", "agreement", "legal accepted"]
    head += [f"{lo}-{hi}°" for lo, hi in bins] + ["illegal rejected"] + cases
    print("| " + " | ".join(head) + " |")
    print("|" + " --- |" * len(head))

    def share(part: list[dict], rule: str, want_legal: bool) -> str:
        if not part:
            return "-"
        ok = sum((r[rule] is None) == want_legal for r in part)
        return f"{100 * ok / len(part):.1f} % ({ok}/{len(part)})"

    for rule in rules:
        agree = sum((r[rule] is None) == r["legal"] for r in rows)
        cells = [rule, f"{100 * agree / len(rows):.1f} %", share(legal, rule, True)]
        for lo, hi in bins:
            cells.append(share([r for r in legal if lo <= r["angle_deg"] < hi], rule, True))
        cells.append(share(illegal, rule, False))
        cells += [share([r for r in illegal if r["case"] == c], rule, False) for c in cases]
        print("| " + " | ".join(cells) + " |")


if __name__ == "__main__":
    raise SystemExit(main())
