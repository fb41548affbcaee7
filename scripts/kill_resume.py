"""Kill ``detect --dataset`` (SIGKILL) at random moments and resume it: nothing lost or redone.

    python scripts/kill_resume.py DATASET --kills 20 --seed 0 [--workers 2] [--work DIR]

One uninterrupted run gives the reference results. Each trial then starts a fresh run, kills
its parent process with SIGKILL after a random delay drawn uniformly over the reference run's
duration (start-up, decoding, computing or writing), and checks:

- the killed run's workers are gone (they exit with their parent);
- every result it left is complete and equal to the reference (every field but the timings);
- a re-run to the end gives every result equal to the reference, and leaves each result the
  killed run had finished untouched (same modification time: not redone);
- the re-run removed the temporary file of a write the kill interrupted (`recon.io.atomic`
  names it ``.<id>.json.<random>.tmp.json``; it is never read as a result).

Prints a row per trial and exits 1 at the first failed check.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import psutil

REPO = Path(__file__).resolve().parents[1]
WORKERS_GONE_S = 30.0  # deadline for the orphan check, not a speed figure


def _command(dataset: Path, out: Path, workers: int) -> list[str]:
    return [sys.executable, "-m", "workbench", "detect", "--dataset", str(dataset), "--out",
            str(out), "--workers", str(workers)]  # fmt: skip


def _env() -> dict[str, str]:
    path = os.environ.get("PYTHONPATH")
    return {**os.environ, "PYTHONPATH": str(REPO) if not path else f"{REPO}{os.pathsep}{path}"}


def _results(out: Path) -> dict[str, tuple[int, Any]]:
    """Each bond result in ``out``: its modification time and its document without timings.

    Hidden files are the temporaries of interrupted atomic writes, not results.
    """
    found = {}
    for path in sorted(out.glob("*.json")):
        if path.name == "summary.json" or path.name.startswith("."):
            continue
        doc = json.loads(path.read_text(encoding="utf-8"))
        doc.pop("timing_s", None)
        found[path.name] = (path.stat().st_mtime_ns, doc)
    return found


def _run(dataset: Path, out: Path, workers: int) -> float:
    start = time.perf_counter()
    done = subprocess.run(_command(dataset, out, workers), env=_env(), capture_output=True,
                          text=True)  # fmt: skip
    if done.returncode != 0:
        raise SystemExit(f"detect failed ({done.returncode}):\n{done.stderr}")
    return time.perf_counter() - start


def _kill_after(dataset: Path, out: Path, workers: int, delay_s: float) -> tuple[int, bool]:
    """Start a run, SIGKILL its parent after ``delay_s``; return (workers seen, all gone)."""
    proc = subprocess.Popen(_command(dataset, out, workers), env=_env(),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    parent = psutil.Process(proc.pid)
    seen: dict[int, psutil.Process] = {}
    deadline = time.perf_counter() + delay_s
    while time.perf_counter() < deadline and proc.poll() is None:
        try:
            seen.update((c.pid, c) for c in parent.children(recursive=True))
        except psutil.NoSuchProcess:
            break
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    _, alive = psutil.wait_procs(list(seen.values()), timeout=WORKERS_GONE_S)
    for p in alive:  # never leave a process behind, even when the check fails
        p.kill()
    return len(seen), not alive


def kill_and_resume(dataset: Path, work: Path, *, kills: int, seed: int, workers: int) -> int:
    """Run the trials; print a row each; return the number of failed checks."""
    reference_dir = work / "reference"
    seconds = _run(dataset, reference_dir, workers)
    reference = {name: doc for name, (_, doc) in _results(reference_dir).items()}
    print(f"reference: {len(reference)} bonds in {seconds:.1f} s ({workers} workers)")
    print(
        "trial  kill at s  finished  workers  gone  partial ok  resumed ok  none redone  temps gone"
    )
    rng = np.random.default_rng(seed)
    failures = 0
    for trial in range(kills):
        out = work / f"trial{trial:02d}"
        delay = float(rng.uniform(0.0, seconds))
        n_workers, gone = _kill_after(dataset, out, workers, delay)
        left = _results(out) if out.is_dir() else {}
        partial_ok = all(doc == reference[name] for name, (_, doc) in left.items())
        _run(dataset, out, workers)
        final = _results(out)
        resumed_ok = {name: doc for name, (_, doc) in final.items()} == reference
        kept = all(final[name][0] == stamp for name, (stamp, _) in left.items())
        no_temporaries = not any(out.glob(".*.tmp.*"))
        checks = (gone, partial_ok, resumed_ok, kept, no_temporaries)
        failures += not all(checks)
        widths = (4, 10, 10, 11, 10)
        shown = "  ".join(f"{c!s:>{w}}" for c, w in zip(checks, widths, strict=True))
        print(f"{trial:5}  {delay:9.2f}  {len(left):8}  {n_workers:7}  {shown}")
        shutil.rmtree(out)
    return failures


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("dataset", type=Path, help="dataset folder (a small one keeps it fast)")
    parser.add_argument("--kills", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--work", type=Path, default=None, help="scratch folder (default: temp)")
    args = parser.parse_args(argv)
    work = args.work or Path(tempfile.mkdtemp(prefix="kill-resume-"))
    try:
        failures = kill_and_resume(
            args.dataset, work, kills=args.kills, seed=args.seed, workers=args.workers
        )
    finally:
        if args.work is None:
            shutil.rmtree(work, ignore_errors=True)
    print("all checks passed" if not failures else f"{failures} trial(s) failed")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
