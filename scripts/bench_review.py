"""Time the review of a results folder, serial beside parallel, in one run.

    python -m scripts.bench_review --dataset D --results R [--serial-bonds 10] [--workers 2]

``R`` is a ``detect --dataset`` folder of ``D`` (made with ``detect`` when it does not exist).
The serial baseline reviews the first ``--serial-bonds`` bonds with one process; the parallel
run reviews every bond with ``--workers`` processes, each into a fresh folder with every
render (overlays, three views, a 24-frame turntable, the vtk.js page). Prints one table and
the time a 100-bond review would take at the parallel rate (the issue's target: 5 minutes).
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _run(command: list[str]) -> float:
    env = {**os.environ, "VTK_DEFAULT_OPENGL_WINDOW": "vtkEGLRenderWindow"}
    start = time.perf_counter()
    subprocess.run(command, cwd=ROOT, env=env, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def _subset(results: Path, out: Path, n: int) -> Path:
    """A copy of ``results`` holding only its first ``n`` bonds (the review reviews those)."""
    out.mkdir(parents=True)
    bonds = sorted(p for p in results.glob("*.json") if p.name != "summary.json")
    for path in bonds[:n]:
        shutil.copy(path, out / path.name)
    shutil.copy(results / "summary.json", out / "summary.json")
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", type=Path, required=True)
    parser.add_argument("--results", type=Path, required=True)
    parser.add_argument("--serial-bonds", type=int, default=10)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--scratch", type=Path, default=Path("/tmp/bench_review"))
    args = parser.parse_args()
    python = sys.executable
    if not (args.results / "summary.json").is_file():
        command = [python, "-m", "workbench", "detect", "--dataset", str(args.dataset)]
        _run([*command, "--out", str(args.results)])
    n_bonds = len([p for p in args.results.glob("*.json") if p.name != "summary.json"])
    shutil.rmtree(args.scratch, ignore_errors=True)
    serial_in = _subset(args.results, args.scratch / "serial_in", args.serial_bonds)
    review = [python, "-m", "workbench", "review"]
    load_start = os.getloadavg()[0]
    serial_s = _run([*review, str(serial_in), "--out", str(args.scratch / "serial"),
                     "--dataset", str(args.dataset), "--workers", "1"])  # fmt: skip
    parallel_s = _run([*review, str(args.results), "--out", str(args.scratch / "parallel"),
                       "--workers", str(args.workers)])  # fmt: skip
    load_end = os.getloadavg()[0]
    peak_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    serial_rate = args.serial_bonds / serial_s
    parallel_rate = n_bonds / parallel_s
    print(f"load average {load_start:.2f} at start, {load_end:.2f} at end")
    print("| run | bonds | workers | wall s | s per bond | bonds per s |")
    print("| --- | --- | --- | --- | --- | --- |")
    print(f"| serial (baseline) | {args.serial_bonds} | 1 | {serial_s:.1f} | "
          f"{serial_s / args.serial_bonds:.2f} | {serial_rate:.3f} |")  # fmt: skip
    print(f"| parallel | {n_bonds} | {args.workers} | {parallel_s:.1f} | "
          f"{parallel_s / n_bonds:.2f} | {parallel_rate:.3f} |")  # fmt: skip
    print(
        f"speed-up {parallel_rate / serial_rate:.2f}x; a 100-bond review at the parallel rate: "
        f"{100 / parallel_rate:.0f} s (target 300 s); largest process peak RSS {peak_mb:.0f} MB"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
