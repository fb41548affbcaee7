"""Score detection results against a dataset's ground truth: legality, coverage, 3D accuracy,
graspable agreement and grasp validity (the measures are defined in ``workbench.evaluate``).

Usage: ``python scripts/eval_recon.py DATASET RESULTS [--json OUT.json]`` where RESULTS holds
``<id>.json`` per bond (``python -m workbench detect --dataset DATASET --out RESULTS``).
The grasp column reads truth/detected: G graspable, u ungraspable, - not computed; ok or BAD is
the plan's validity on the true centrelines.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from recon.errors import InputError
from recon.io.jsonfile import write_json
from workbench.evaluate import evaluate_results, format_report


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
        report = evaluate_results(dataset, Path(args.results))
    except InputError as exc:
        print(f"eval_recon: error: {exc}", file=sys.stderr)
        return 1
    print(format_report(report))
    if args.json:
        write_json(args.json, report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
