"""Grasp validity against yield for planning margins, on a dataset with ground truth.

Each bond whose truth is legal is detected once (`recon.detect.detect_bond`, default settings)
and planned with every margin asked for (`grasp.plan.plan_grasp`): ``0`` is the paper's literal
plan, ``auto`` tightens each condition by k times the reconstruction's local uncertainty
(``auto:K`` for another k), a number is a fixed margin in µm. Reported per margin:

- yield: share of the legal bonds with a plan;
- validity: share of the plans whose points lie within 15 µm of the true fibre they claim,
  with the primaries on opposite sides of the true bond point and Conditions 2-5 holding on
  the true centrelines exactly (``strict``) or within the evaluation's 10 µm / 2 degrees;
- recall: share of the truly graspable bonds (truth ``graspable``, the literal conditions on
  the true centrelines) with a plan, and how many of them this margin turns away.

    .venv/bin/python scripts/eval_margin.py DATASET --margins 0 auto 5 10 --plot docs/x.png

Long runs split: ``--bonds 0:55 --rows-out part1.jsonl`` (and so on) in parallel, then
``--rows-in part*.jsonl`` tabulates them.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict, dataclass, replace
from pathlib import Path

from grasp.params import GraspParams
from grasp.plan import plan_grasp
from grasp.validate import check_on_truth
from recon.detect import detect_bond
from recon.io.calib import read_calib
from recon.io.dataset import read_dataset
from recon.io.images import read_image
from recon.io.truth import read_truth
from recon.params import DetectConfig, PreprocessConfig
from recon.polyline import match_to_truth


@dataclass(frozen=True)
class _Plan:
    planned: bool
    strict: bool | None  # None without a plan
    tolerant: bool | None
    binding: str | None  # the condition that fails on the truth, for an invalid plan


def _params(margin: str) -> GraspParams:
    if margin.startswith("auto"):
        k = float(margin.split(":", 1)[1]) if ":" in margin else GraspParams().margin_k
        return GraspParams(margin="auto", margin_k=k)
    return GraspParams(margin="fixed", margin_um=float(margin))


def _score(fibers, truth, params: GraspParams) -> _Plan:
    plan = plan_grasp(fibers, params, None)  # frame N: the turn and targets are not scored
    if not plan.graspable or plan.primary is None or plan.secondary is None:
        return _Plan(False, None, None, None)
    true = {n: truth.fibers[n].centerline_um for n in ("A", "B")}
    claimed = match_to_truth({"A": fibers.fiber_a_um, "B": fibers.fiber_b_um}, true).names[
        str(plan.primary_fiber)
    ]
    literal = replace(params, margin="fixed", margin_um=0.0)
    args = (plan.primary, plan.secondary, claimed, true, truth.bond_point_um, literal)
    strict = check_on_truth(*args, tol_um=0.0, tol_deg=0.0)
    tolerant = check_on_truth(*args)
    binding = None
    if not strict.valid:
        m = strict.margins
        worst = {
            "on-fibre": 15.0 - float(strict.on_fiber_um.max()),
            "2": float(m.bond_um.min()),
            "3": float(m.adjacent_um.min()),
            "4": float(m.end_um.min()),
            "5": float(m.straight_deg.min()),
            "sides": 0.0 if m.opposite_sides else -1.0,
        }
        binding = min(worst, key=lambda key: worst[key])
    return _Plan(True, strict.valid, tolerant.valid, binding)


def _detect_rows(dataset, bonds, settings, rows_out) -> list[dict]:
    """Detect each truly legal bond once and score its plan for every margin."""
    calib = read_calib(dataset.calib)
    rows = []
    for n, entry in enumerate(bonds):
        if entry.truth is None:
            continue
        truth = read_truth(entry.truth)
        if not truth.legal:
            continue
        images = [read_image(entry.images[c], size=calib.image_size) for c in ("C1", "C2")]
        fibers = detect_bond(*images, calib, DetectConfig(), PreprocessConfig()).fibers
        row = {"id": entry.id, "graspable": bool(truth.graspable), "legal": fibers is not None}
        for margin, params in settings.items():
            row[margin] = None if fibers is None else _score(fibers, truth, params)
        rows.append(row)
        if rows_out:
            plain = {k: asdict(v) if isinstance(v, _Plan) else v for k, v in row.items()}
            with open(rows_out, "a", encoding="utf-8") as out:
                out.write(json.dumps(plain) + "\n")
        print(f"{n + 1}/{len(bonds)} {entry.id}", file=sys.stderr, flush=True)
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("dataset", help="dataset folder or its dataset.json")
    parser.add_argument("--margins", nargs="+", default=["0", "auto", "5", "10"])
    parser.add_argument("--plot", default=None, help="write validity against yield here (PNG)")
    parser.add_argument("--json", default=None, help="write the table as JSON here")
    parser.add_argument("--bonds", default=None, help="a slice START:STOP of the bonds only")
    parser.add_argument("--rows-out", default=None, help="append each bond's row here (JSONL)")
    parser.add_argument(
        "--rows-in", nargs="+", default=None, help="tabulate these row files; detect nothing"
    )
    args = parser.parse_args(argv)
    path = Path(args.dataset)
    dataset = read_dataset(path / "dataset.json" if path.is_dir() else path)
    settings = {m: _params(m) for m in args.margins}
    if args.rows_in:
        rows = [
            {k: _Plan(**v) if isinstance(v, dict) else v for k, v in json.loads(line).items()}
            for name in args.rows_in
            for line in Path(name).read_text(encoding="utf-8").splitlines()
            if line.strip()
        ]
    else:
        start, _, stop = (args.bonds or ":").partition(":")
        chosen = dataset.bonds[int(start or 0) : int(stop) if stop else None]
        rows = _detect_rows(dataset, chosen, settings, args.rows_out)
    table = []
    graspable = [r for r in rows if r["graspable"]]
    for margin in settings:
        plans = [r[margin] for r in rows if r[margin] is not None and r[margin].planned]
        strict = sum(bool(p.strict) for p in plans)
        tolerant = sum(bool(p.tolerant) for p in plans)
        kept = sum(r[margin] is not None and r[margin].planned for r in graspable)
        binding: dict[str, int] = {}
        for p in plans:
            if p.binding:
                binding[p.binding] = binding.get(p.binding, 0) + 1
        table.append(
            {
                "margin": margin,
                "bonds": len(rows),
                "plans": len(plans),
                "yield": len(plans) / len(rows) if rows else None,
                "validity_strict": strict / len(plans) if plans else None,
                "validity_tolerant": tolerant / len(plans) if plans else None,
                "recall": kept / len(graspable) if graspable else None,
                "turned_away": len(graspable) - kept,
                "invalid_by_condition": binding,
            }
        )
    print(f"{len(rows)} truly legal bonds, {len(graspable)} truly graspable; {dataset.name}")
    print("| margin | plans | yield | validity (strict) | validity (10 µm / 2°) | recall | "
          "graspable turned away | invalid plans by failing condition |")  # fmt: skip
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for t in table:
        print(
            f"| {t['margin']} | {t['plans']} | {100 * (t['yield'] or 0):.1f} % | "
            f"{100 * (t['validity_strict'] or 0):.1f} % | "
            f"{100 * (t['validity_tolerant'] or 0):.1f} % | {100 * (t['recall'] or 0):.1f} % | "
            f"{t['turned_away']} | {json.dumps(t['invalid_by_condition'])} |"
        )
    if args.json:
        Path(args.json).write_text(json.dumps(table, indent=1), encoding="utf-8")
    if args.plot:
        _plot(table, Path(args.plot))
    return 0


def _plot(table: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.6), dpi=100)
    x = [100 * t["yield"] for t in table]
    for key, style, label in (
        ("validity_strict", "o-", "strict (conditions exactly)"),
        ("validity_tolerant", "s--", "within 10 µm / 2°"),
    ):
        y = [100 * t[key] for t in table]
        ax.plot(x, y, style, label=label)
        if key == "validity_strict":
            for xi, yi, t in zip(x, y, table, strict=True):
                ax.annotate(t["margin"], (xi, yi), textcoords="offset points", xytext=(4, -10))
    ax.axhline(99.0, color="grey", lw=0.8, ls=":")
    ax.set_xlabel("yield (% of legal bonds planned)")
    ax.set_ylabel("validity on the true fibres (%)")
    ax.set_title("Grasp plans: validity against yield by margin", fontsize=10)
    ax.legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
