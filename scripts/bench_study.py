"""Benchmark a study strictly serially, serially and on two Dask workers in one run; a table.

Run from the repository root under the shared benchmark lock::

    python -m workbench synth D --n 200 --seed 7301
    flock /tmp/bench.lock .venv/bin/python -m scripts.bench_study --dataset D [--workers 2]

Three studies of the same dataset, each a fresh subprocess into a fresh folder (nothing is
resumed), their peak RSS that child's:

- **strictly serial**: one process on one thread, each bond decoded just before it computes,
  OpenCV held to one thread (`run_study` with ``prefetch=False``): what "serial" meant before
  the executor decoded the next bond on a thread (issue 14);
- **serial**: ``study D --out T/serial --workers 1``, one process, decoding the next bond on
  a thread while it computes the current one (the baseline of the targets);
- **Dask**: a ``LocalCluster`` of ``--workers`` processes of one thread each, started here
  before the timing as `workbench.executor.local_cluster` starts it for ``--scheduler
  local`` (preloading the study's module), and the same study run against it (``--scheduler
  tcp://...``); each worker's CPU seconds and peak RSS are read from the worker itself.

All three tables must agree in every column but the timings (exit 1 otherwise). Printed:
bonds per second of each, the speed-up against serial and against strictly serial (the first
is scaling and overlap mixed; against the strictly serial run the serial run's own gain from
overlapping decoding shows apart), the CPU seconds (Dask: the study's process and the workers')
and the cores each kept busy, the speed-up two cores allow against the serial run, what Dask's
task stream says of the workers (seconds computing, idle before the first task and after the
last), the 1000-bond time extrapolated from the Dask rate (and with the cluster's own
start-up, timed apart), and the load average before and after (the machine is shared).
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


_STRICT = "import sys; from scripts.bench_study import strictly_serial_study; "
_STRICT += "strictly_serial_study(*sys.argv[1:])"


def _study(
    dataset: Path, out: Path, *extra: str, strict: bool = False
) -> tuple[float, float, float]:
    """Wall and CPU seconds and peak RSS (MB) of one study subprocess.

    ``strict`` runs `strictly_serial_study` instead of the ``study`` command."""
    if strict:
        cmd = [sys.executable, "-c", _STRICT, str(dataset), str(out)]
    else:
        cmd = [sys.executable, "-m", "workbench", "study", str(dataset), "--out", str(out), *extra]
    with tempfile.TemporaryFile() as stderr:
        start = time.perf_counter()
        child = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=stderr,
                                 env=os.environ | ONE_THREAD_ENV)  # fmt: skip
        _, status, usage = os.wait4(child.pid, 0)
        seconds = time.perf_counter() - start
        child.returncode = os.waitstatus_to_exitcode(status)
        if child.returncode not in (0, 1):  # 1: some bond failed, which the table shows
            stderr.seek(0)
            sys.stderr.write(stderr.read().decode(errors="replace"))
            raise SystemExit(f"study exited {child.returncode}")
    return seconds, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024


def strictly_serial_study(dataset: str, out: str) -> None:
    """``study DATASET --out OUT --workers 1`` on one thread: no decoding ahead, OpenCV on one."""
    import cv2

    from workbench.cli.study import dataset_file, load_stage_configs
    from workbench.study.run import run_study

    cv2.setNumThreads(1)
    config, preprocess, grasp = load_stage_configs(None)
    run_study(dataset_file(Path(dataset)), out, config=config, preprocess=preprocess,
              grasp=grasp, workers=1, prefetch=False)  # fmt: skip


def _busy(stream: list[dict], start: float, end: float) -> dict[str, tuple[float, float, float]]:
    """Per worker, from Dask's task stream: seconds computing, idle before the first task and
    after the last, within the study run from ``start`` to ``end`` (epoch seconds)."""
    spans: dict[str, list[tuple[float, float]]] = {}
    for task in stream:
        for piece in task["startstops"]:
            if piece["action"] == "compute":
                spans.setdefault(task["worker"], []).append((piece["start"], piece["stop"]))
    return {
        worker: (sum(b - a for a, b in s), min(a for a, _ in s) - start, end - max(b for _, b in s))
        for worker, s in spans.items()
    }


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
        strict_s, strict_cpu, strict_mb = _study(args.dataset, root / "strict", strict=True)
        serial_s, serial_cpu, serial_mb = _study(args.dataset, root / "serial", "--workers", "1")
        # Imported here so the serial runs' numbers owe nothing to a cluster in this process.
        from dask.distributed import Client, get_task_stream

        from workbench.executor import local_cluster

        cluster_start = time.perf_counter()
        cluster = local_cluster(args.workers, preload=("workbench.study.bond",))
        cluster_s = time.perf_counter() - cluster_start
        try:
            with Client(cluster) as client:
                before = client.run(_worker_usage)
                with get_task_stream(client) as stream:  # its data arrive as the block ends
                    started = time.time()
                    dask_s, client_cpu, _ = _study(
                        args.dataset, root / "dask", "--scheduler", cluster.scheduler_address
                    )
                    ended = time.time()
                busy = _busy(stream.data, started, ended)
                after = client.run(_worker_usage)
        finally:
            cluster.close()
        dask_cpu = client_cpu + sum(after[w][0] - before[w][0] for w in after)
        peaks = sorted(usage[1] for usage in after.values())
        timings = [c for c in NAMES if c.endswith("_s")]
        tables = {
            run: pq.read_table(root / run / "bonds.parquet").drop(timings)
            for run in ("strict", "serial", "dask")
        }
        serial = tables["serial"]
        differing = [
            (run, name)
            for run in ("strict", "dask")
            for name in serial.column_names
            if not serial.column(name).equals(tables[run].column(name))
        ]
        identical = not differing and all(t.equals(serial) for t in tables.values())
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
    print(f"{'strictly serial (1 thread)':24} {strict_s:8.1f} {n / strict_s:8.2f} "
          f"{serial_s / strict_s:9.2f} {strict_cpu:8.1f} {strict_cpu / strict_s:10.2f} "
          f"{strict_mb:14.0f}")  # fmt: skip
    print(f"{'serial (1 process)':24} {serial_s:8.1f} {n / serial_s:8.2f} {1.0:9.2f} "
          f"{serial_cpu:8.1f} {serial_cpu / serial_s:10.2f} {serial_mb:14.0f}")  # fmt: skip
    rss = " / ".join(f"{p:.0f}" for p in peaks)
    print(f"{f'Dask, {args.workers} workers':24} {dask_s:8.1f} {n / dask_s:8.2f} "
          f"{speedup:9.2f} {dask_cpu:8.1f} {dask_cpu / dask_s:10.2f} {rss:>14}")  # fmt: skip
    print(f"speed-up {speedup:.2f} against serial (target >= {TARGET_SPEEDUP}; at most "
          f"{bound:.2f} on {args.workers} cores against this serial run), {strict_s / dask_s:.2f} "
          f"against strictly serial (serial itself {strict_s / serial_s:.2f}); 1000 bonds "
          f"extrapolated {per_1000:.0f} s (target <= {TARGET_1000_S:.0f} s)")  # fmt: skip
    print(f"the cluster's start-up (its workers' imports included) took {cluster_s:.1f} s, outside "
          f"the Dask row: a study that starts its own cluster pays it once, 1000 bonds then "
          f"{per_1000 + cluster_s:.0f} s")  # fmt: skip
    for worker, (computing, idle_start, idle_end) in sorted(busy.items()):
        print(f"Dask worker {worker}: computing {computing:.1f} s of the study's {dask_s:.1f} s "
              f"({computing / dask_s:.0%}); idle {idle_start:.1f} s before its first task, "
              f"{idle_end:.1f} s after its last")  # fmt: skip
    print(f"tables identical but for timings: {identical}")
    ids = serial.column("id").to_pylist()
    for run, name in differing:
        a, b = serial.column(name).to_pylist(), tables[run].column(name).to_pylist()
        rows = [f"{i}: {x!r} / {y!r}" for i, x, y in zip(ids, a, b, strict=True) if x != y]
        print(f"  {name} (serial / {run}): " + "; ".join(rows[:5]))
    return 0 if identical else 1


if __name__ == "__main__":
    raise SystemExit(main())
