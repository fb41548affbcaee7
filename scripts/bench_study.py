"""Benchmark a study serially and on two Dask workers in the same run; print a table.

Run from the repository root under the shared benchmark lock::

    python -m workbench synth D --n 200 --seed 7301
    flock /tmp/bench.lock .venv/bin/python -m scripts.bench_study --dataset D [--workers 2]

The serial study (``study D --out T/serial --workers 1``, one process: the baseline) runs as a
subprocess; its peak RSS is that child's. Then a Dask ``LocalCluster`` of ``--workers``
processes with one thread each is started here and the same study runs against it as a
subprocess (``--scheduler tcp://...``, into a fresh folder, so nothing is resumed); each
worker's peak RSS is read from the worker itself at the end. Both runs' tables must agree in
every column but the timings (exit 1 otherwise). Printed: bonds per second of each, the
speed-up, the CPU seconds (serial: its process; Dask: the study's process and the workers') and
the cores they kept busy, the speed-up two cores allow against this serial run (which decodes
on a thread beside its computing), the 1000-bond time extrapolated from the Dask rate, and the
load average before and after (the machine is shared).
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pyarrow.parquet as pq

from recon.io.dataset import read_dataset
from recon.parallel import ONE_THREAD_ENV
from workbench.study.table import NAMES

TARGET_SPEEDUP = 1.7
TARGET_1000_S = 300.0


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _study(dataset: Path, out: Path, *extra: str) -> tuple[float, float]:
    """Wall and CPU seconds of one study subprocess."""
    start, cpu = time.perf_counter(), _children_cpu_s()
    cmd = [sys.executable, "-m", "workbench", "study", str(dataset), "--out", str(out), *extra]
    done = subprocess.run(cmd, capture_output=True, text=True, env=os.environ | ONE_THREAD_ENV)
    seconds = time.perf_counter() - start
    if done.returncode not in (0, 1):  # 1: some bond failed, which the table shows
        sys.stderr.write(done.stderr)
        raise SystemExit(f"study exited {done.returncode}")
    return seconds, _children_cpu_s() - cpu


def _worker_usage() -> tuple[float, float]:
    """A Dask worker's CPU seconds so far and peak RSS (MB)."""
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024


def main(argv: list[str] | None = None) -> int:
    """Time the study both ways and print the table."""
    parser = argparse.ArgumentParser(description="Study throughput, serial and on Dask.")
    parser.add_argument("--dataset", type=Path, required=True, help="dataset folder")
    parser.add_argument("--workers", type=int, default=2, help="Dask worker processes")
    parser.add_argument("--keep", type=Path, default=None, help="keep the studies here")
    args = parser.parse_args(argv)
    n = len(read_dataset(args.dataset / "dataset.json").bonds)
    load_start = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="bench_study_") as tmp:
        root = args.keep or Path(tmp)
        serial_s, serial_cpu = _study(args.dataset, root / "serial", "--workers", "1")
        serial_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
        # Imported here so the serial run's numbers owe nothing to a cluster in this process.
        from dask.distributed import Client

        from workbench.executor import local_cluster

        cluster = local_cluster(args.workers)
        try:
            with Client(cluster) as client:
                before = client.run(_worker_usage)
                dask_s, client_cpu = _study(
                    args.dataset, root / "dask", "--scheduler", cluster.scheduler_address
                )
                after = client.run(_worker_usage)
        finally:
            cluster.close()
        dask_cpu = client_cpu + sum(after[w][0] - before[w][0] for w in after)
        peaks = sorted(usage[1] for usage in after.values())
        timings = [c for c in NAMES if c.endswith("_s")]
        serial = pq.read_table(root / "serial" / "bonds.parquet").drop(timings)
        dask = pq.read_table(root / "dask" / "bonds.parquet").drop(timings)
        identical = serial.equals(dask)
        differing = [
            name
            for name in serial.column_names
            if not serial.column(name).equals(dask.column(name))
        ]
    load_end = os.getloadavg()
    speedup = serial_s / dask_s
    per_1000 = dask_s / n * 1000
    # The serial run decodes the next bond on a thread while it computes (and OpenCV uses its
    # own threads), so it keeps more than one core busy: with its CPU spread over the workers'
    # cores, no run can beat serial by more than cores x serial wall / serial CPU.
    bound = args.workers * serial_s / serial_cpu
    print(f"{n} bonds; load average {load_start[0]:.2f} at start, {load_end[0]:.2f} at end")
    print(f"{'run':24} {'seconds':>8} {'bonds/s':>8} {'speed-up':>9} {'CPU s':>8} "
          f"{'cores busy':>10} {'peak RSS MB':>14}")  # fmt: skip
    print(f"{'serial (1 process)':24} {serial_s:8.1f} {n / serial_s:8.2f} {1.0:9.2f} "
          f"{serial_cpu:8.1f} {serial_cpu / serial_s:10.2f} {serial_mb:14.0f}")  # fmt: skip
    rss = " / ".join(f"{p:.0f}" for p in peaks)
    print(f"{f'Dask, {args.workers} workers':24} {dask_s:8.1f} {n / dask_s:8.2f} "
          f"{speedup:9.2f} {dask_cpu:8.1f} {dask_cpu / dask_s:10.2f} {rss:>14}")  # fmt: skip
    print(f"speed-up {speedup:.2f} (target >= {TARGET_SPEEDUP}; at most {bound:.2f} on "
          f"{args.workers} cores against this serial run); 1000 bonds extrapolated "
          f"{per_1000:.0f} s (target <= {TARGET_1000_S:.0f} s)")  # fmt: skip
    print(f"tables identical but for timings: {identical}")
    if differing:
        ids = serial.column("id").to_pylist()
        for name in differing:
            a, b = serial.column(name).to_pylist(), dask.column(name).to_pylist()
            rows = [f"{i}: {x!r} / {y!r}" for i, x, y in zip(ids, a, b, strict=True) if x != y]
            print(f"  {name} (serial / Dask): " + "; ".join(rows[:5]))
    return 0 if identical else 1


if __name__ == "__main__":
    raise SystemExit(main())
