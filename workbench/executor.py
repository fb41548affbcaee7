"""The bond executor: one picklable piece of work per bond of a dataset, resumed, run in parallel.

`run_bonds` is what `detect --dataset`, the pipeline's detection and the studies call:

1. Results of this stage in ``out_dir`` whose bond is not in the list are removed (they were
   made for another dataset, or a bond that left this one), and so are the temporary files of
   writes a killed run left (one run at a time per folder).
2. Resume: a bond whose ``out_dir/<id>.json`` carries the provenance block its inputs,
   parameters and code give now (`workbench.provenance`) is not redone; a result made from
   anything else is removed at once, so no stale file is left looking current.
3. What is left runs in this process (one worker, or one bond), in a local pool of processes
   with one numerical thread each, forked from a server that has imported the work's modules
   (`recon.parallel.process_pool`, started only when there is work left), or on a Dask
   cluster when a scheduler address is given (``"local"`` starts a `LocalCluster` of
   ``workers`` processes).

Each worker runs a run of consecutive bonds and decodes the next bond's inputs on a thread
while it computes the current one (image decoding releases the GIL); ``prefetch=False``
decodes each bond in line instead (one thread: the strictly serial run of
``scripts/bench_study.py``). A bond's document is written atomically with its provenance
block as soon as it is done, so a run killed at any moment keeps every finished bond. Every
bond's work is independent of the others and of the worker that ran it, so the results are
those of a serial run.

Bad input or an unexpected error on one bond (and a failed write of its result) is recorded in
its outcome; the other bonds go on.
"""

from __future__ import annotations

import functools
import importlib
import itertools
import logging
import math
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, Protocol

from recon.errors import FormatError, InputError
from recon.io.dataset import BondEntry
from recon.io.jsonfile import load_json, write_json
from recon.parallel import ONE_THREAD_ENV, default_workers, process_pool
from workbench.provenance import KEY, is_current, provenance, stage_of

if TYPE_CHECKING:
    from dask.distributed import LocalCluster

logger = logging.getLogger("fiberbond.executor")

LOCAL_SCHEDULER = "local"
"""The scheduler address that starts a Dask `LocalCluster` of ``workers`` processes."""

_Progress = Callable[["BondOutcome"], None] | None
MAX_CHUNK = 16
"""The most bonds a worker is given at once (a worker's outcomes come back a chunk at a time)."""


class BondWork(Protocol):
    """What the executor runs for each bond; an instance must pickle (e.g. a frozen dataclass).

    ``load`` reads a bond's inputs (run ahead on a thread while the previous bond computes),
    ``compute`` turns them into the bond's result document (a JSON object, the provenance
    block is added by the executor), ``summarise`` picks from a result document the few
    fields the caller counts (for a resumed bond, from the stored file: raise `FormatError`
    or `KeyError` if they are not there, and the bond is redone).
    """

    def load(self, entry: BondEntry) -> Any: ...

    def compute(self, entry: BondEntry, loaded: Any) -> Mapping[str, Any]: ...

    def summarise(self, doc: Mapping[str, Any]) -> Mapping[str, Any]: ...


@dataclass(frozen=True)
class BondOutcome:
    """What became of one bond."""

    id: str
    status: Literal["done", "resumed", "failed"]
    path: Path | None  # the result file (None when failed)
    summary: Mapping[str, Any]  # BondWork.summarise of its result; empty when failed
    error: str | None  # one line naming the bad file, or the internal error


@dataclass(frozen=True)
class _Task:
    entry: BondEntry
    target: Path
    block: dict[str, Any]


def run_bonds(
    work: BondWork,
    bonds: Sequence[BondEntry],
    out_dir: str | Path,
    *,
    stage: str,
    inputs: Callable[[BondEntry], Mapping[str, str | Path]],
    params: Mapping[str, Any],
    workers: int | None = None,
    scheduler: str | None = None,
    overwrite: bool = False,
    progress: Callable[[BondOutcome, int, int], None] | None = None,
    prefetch: bool = True,
    preload: Sequence[str] = (),
) -> list[BondOutcome]:
    """Run ``work`` on every bond not already done into ``out_dir/<id>.json``.

    Parameters
    ----------
    work : the per-bond work (`BondWork`), picklable.
    bonds : the bonds, with ids that are safe file names (the dataset reader checks them).
    out_dir : the stage's folder (made if missing).
    stage : the stage's name, recorded in each result's provenance block.
    inputs : a bond's input files by role (e.g. ``{"C1": ..., "C2": ..., "calib": ...}``).
    params : every parameter that changes the result (JSON values).
    workers : processes (default: the cores of this machine); 1 runs in this process.
    scheduler : a Dask scheduler address (``tcp://host:port``), or ``"local"``; None for
        the local process pool.
    overwrite : redo every bond, even one whose result is current.
    progress : called in this process as ``progress(outcome, done, to_run)`` for each bond
        that runs (not the resumed ones), as its outcome comes in: one by one for bonds run
        in this process, a batch at a time from workers. For a progress bar.
    prefetch : decode the next bond's inputs on a thread while the current one computes (in
        every worker); False decodes each bond just before computing it, on the one thread.
    preload : the modules ``work`` runs on (its heavy imports): in the local pool imported once
        in the server before it forks the workers (`recon.parallel.process_pool`), on a Dask
        `LocalCluster` by each worker as it starts, in this process while the first bond's
        inputs decode.

    Returns
    -------
    One outcome per bond, in the order of ``bonds``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ids = {entry.id for entry in bonds}
    # A run killed while writing leaves the temporary file of that write (never a half result).
    for entry_id in ids:
        for leftover in out.glob(f".{entry_id}.json.*.tmp.json"):
            _remove(leftover)
    remove_foreign_results(out, stage, ids)
    outcomes: dict[str, BondOutcome] = {}
    pending: list[_Task] = []
    for entry in bonds:
        target = out / f"{entry.id}.json"
        try:
            block = provenance(stage, inputs(entry), params)
        except InputError as exc:
            outcomes[entry.id] = BondOutcome(entry.id, "failed", None, {}, str(exc))
            continue
        resumed = None if overwrite else _resume(work, target, block)
        if resumed is not None:
            outcomes[entry.id] = BondOutcome(entry.id, "resumed", target, resumed, None)
            continue
        _remove(target)
        pending.append(_Task(entry, target, block))
    n_workers = min(workers or default_workers(), len(pending))
    logger.info(
        "%s: %d bonds resumed, %d to run on %s",
        stage,
        len(bonds) - len(pending),
        len(pending),
        scheduler or f"{max(n_workers, 1)} process(es)",
    )
    report: _Progress = None
    if progress is not None:
        counter, user = itertools.count(1), progress

        def _report(outcome: BondOutcome) -> None:
            user(outcome, next(counter), len(pending))

        report = _report

    if scheduler is not None and pending:
        n = workers or default_workers()
        done = _run_dask(work, pending, scheduler, n, report, prefetch, preload)
    elif n_workers <= 1:
        done = _run_chunk(work, pending, report, prefetch, preload)
    else:
        done = _run_pool(work, pending, n_workers, report, prefetch, preload)
    outcomes.update((o.id, o) for o in done)
    return [outcomes[entry.id] for entry in bonds]


def remove_foreign_results(out_dir: Path, stage: str, ids: Iterable[str]) -> list[Path]:
    """Remove the results ``stage`` made in ``out_dir`` for bonds other than ``ids``.

    Only files carrying a provenance block of that stage are touched, so other files a user
    keeps in the folder are left alone. Returns the removed paths.
    """
    keep = set(ids)
    removed = []
    for path in sorted(out_dir.glob("*.json")):
        if path.stem in keep or path.name.startswith(".") or not path.is_file():
            continue
        try:
            doc = load_json(path)
        except FormatError:
            continue
        if stage_of(doc) == stage:
            logger.info("removing %s: its bond is not in the dataset", path)
            _remove(path)
            removed.append(path)
    return removed


def _resume(work: BondWork, target: Path, block: Mapping[str, Any]) -> Mapping[str, Any] | None:
    """The summary of ``target`` if it is a current result of ``block``'s inputs, else None."""
    if not target.is_file():
        return None
    try:
        doc = load_json(target)
        if not is_current(doc, block):
            return None
        return work.summarise(doc)
    except (FormatError, KeyError):
        return None


def chunk_sizes(n_tasks: int, n_workers: int) -> list[int]:
    """Guided self-scheduling: each chunk takes a share of what is left, the last ones one bond.

    A worker decodes the next bond of its chunk while computing the current one, so long
    chunks keep decoding overlapped; chunks shrinking to single bonds at the end leave the
    workers finishing within about one bond of each other (equal chunks left up to a whole
    chunk on one worker while the others idled).
    """
    sizes, left = [], n_tasks
    while left > 0:
        size = min(MAX_CHUNK, max(1, math.ceil(left / (2 * n_workers))))
        sizes.append(size)
        left -= size
    return sizes


def _chunks(tasks: list[_Task], n_workers: int) -> list[list[_Task]]:
    ends = list(itertools.accumulate(chunk_sizes(len(tasks), n_workers)))
    return [tasks[start:end] for start, end in zip([0, *ends], ends, strict=False)]


def _run_pool(
    work: BondWork,
    tasks: list[_Task],
    n_workers: int,
    progress: _Progress,
    prefetch: bool,
    preload: Sequence[str],
) -> list[BondOutcome]:
    chunks = _chunks(tasks, n_workers)
    outcomes: list[BondOutcome] = []
    with process_pool(n_workers, preload) as pool:
        futures: dict[Future[list[BondOutcome]], list[_Task]] = {
            pool.submit(_run_chunk, work, chunk, None, prefetch): chunk for chunk in chunks
        }
        try:
            for future in as_completed(futures):
                try:
                    batch = future.result()
                except BrokenProcessPool as exc:
                    batch = _lost(futures[future], f"a worker process died ({exc})")
                outcomes.extend(_reported(batch, progress))
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise
    return outcomes


def _run_dask(
    work: BondWork,
    tasks: list[_Task],
    scheduler: str,
    n_workers: int,
    progress: _Progress,
    prefetch: bool,
    preload: Sequence[str],
) -> list[BondOutcome]:
    # Imported here: Dask is only needed when a scheduler is named.
    from dask.distributed import Client
    from dask.distributed import as_completed as dask_completed

    cluster = None
    if scheduler == LOCAL_SCHEDULER:
        module = type(work).__module__
        own = () if module == "__main__" else (module,)
        cluster = local_cluster(n_workers, preload=(*preload, *own))
        client = Client(cluster)
    else:
        client = Client(scheduler)
    outcomes: list[BondOutcome] = []
    try:
        _warn_trimmed_workers(client)
        threads: dict[str, int] = client.nthreads()  # type: ignore[assignment]
        chunks = _chunks(tasks, max(1, sum(threads.values())))
        n = len(chunks)
        futures = client.map(_run_chunk, [work] * n, chunks, [None] * n, [prefetch] * n, pure=False)
        chunk_of = {future.key: chunk for future, chunk in zip(futures, chunks, strict=True)}
        for future in dask_completed(futures):
            try:
                batch = future.result()
            except Exception as exc:  # a worker lost for good: its bonds failed, not the run
                batch = _lost(chunk_of[future.key], f"a Dask worker failed ({exc})")
            outcomes.extend(_reported(batch, progress))
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return outcomes


DASK_MALLOC_SETTING = "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_"
"""Dask's default for its workers' ``MALLOC_TRIM_THRESHOLD_`` (64 KiB), unset by `local_cluster`."""
DASK_PROFILE_SETTING = "distributed.worker.profile.enabled"
"""Dask's statistical profiler of its workers (on by default), turned off by `local_cluster`."""


def local_cluster(n_workers: int, preload: Sequence[str] = ()) -> LocalCluster:
    """A Dask `LocalCluster` of ``n_workers`` processes of one thread, set up as the local pool.

    Each worker computes on one numerical thread (`ONE_THREAD_ENV`), and starts with glibc's
    default memory allocation: Dask sets ``MALLOC_TRIM_THRESHOLD_=65536`` in its workers,
    which turns off glibc's adaptive mmap threshold, so every temporary array of a
    full-resolution image (5-20 MB) is mapped and zeroed afresh by the kernel; on the study's
    bonds that cost 40 % more CPU per bond, most of it system time (docs/benchmarks.md,
    issue 10). Dask's statistical profiler is off: every 10 ms the worker's event loop takes
    the computing thread's stack and merges it into the profile (holding the GIL), a few per
    cent of a core per worker, for the dashboard's profile page only. Each worker imports the
    ``preload`` modules (e.g. the work's own module) as it starts, so its first task does not
    wait for the imports (about 1.5 s per worker process). The dashboard is served on a free
    port (``":0"``): on a shared machine another cluster may hold 8787.
    """
    import dask.config
    from dask.distributed import LocalCluster

    with dask.config.set({DASK_MALLOC_SETTING: None, DASK_PROFILE_SETTING: False}):
        return LocalCluster(
            n_workers=n_workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=":0",
            env=dict(ONE_THREAD_ENV),
            preload=list(preload),
        )


def _malloc_trim_threshold() -> str | None:
    """This process's ``MALLOC_TRIM_THRESHOLD_`` (run on each Dask worker)."""
    return os.environ.get("MALLOC_TRIM_THRESHOLD_")


def _warn_trimmed_workers(client: Any) -> None:
    settings = client.run(_malloc_trim_threshold)
    trimmed = sorted(addr for addr, value in settings.items() if value is not None)
    if trimmed:
        logger.warning(
            "%d of %d Dask workers run with MALLOC_TRIM_THRESHOLD_ set (Dask's default), which "
            "costs about 40 %% more CPU per bond: start them with the Dask setting %s: null "
            "(docs/studies.md)",
            len(trimmed),
            len(settings),
            DASK_MALLOC_SETTING,
        )


def _lost(tasks: list[_Task], why: str) -> list[BondOutcome]:
    logger.error("bonds %s: %s", ", ".join(t.entry.id for t in tasks), why)
    return [BondOutcome(t.entry.id, "failed", None, {}, f"internal error: {why}") for t in tasks]


def _reported(batch: list[BondOutcome], progress: _Progress) -> list[BondOutcome]:
    if progress is not None:
        for outcome in batch:
            progress(outcome)
    return batch


def _run_chunk(
    work: BondWork,
    tasks: list[_Task],
    progress: _Progress = None,
    prefetch: bool = True,
    preload: Sequence[str] = (),
) -> list[BondOutcome]:
    """Run consecutive bonds, decoding the next one's inputs while the current one computes.

    ``progress`` (in-process runs only: it does not travel to workers) hears of each bond.
    ``preload`` (in-process runs: a pool's or cluster's workers have them already) is imported
    while the first bond decodes, so a run in this process starts reading at once and its
    imports overlap the decoding (which releases the GIL). Without ``prefetch`` each bond is
    decoded just before it computes, on this thread (after the imports)."""
    if not tasks:  # everything resumed: nothing to import for
        return []
    outcomes = []
    if not prefetch:
        _import(preload)
        for task in tasks:
            loaded = functools.partial(work.load, task.entry)
            outcomes.extend(_reported([_finish(work, task, loaded)], progress))
        return outcomes
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="bond-reader") as reader:
        ahead = reader.submit(work.load, tasks[0].entry)
        _import(preload)
        for i, task in enumerate(tasks):
            loading = ahead
            if i + 1 < len(tasks):
                ahead = reader.submit(work.load, tasks[i + 1].entry)
            outcomes.extend(_reported([_finish(work, task, loading.result)], progress))
    return outcomes


def _import(modules: Sequence[str]) -> None:
    for module in modules:
        importlib.import_module(module)


def _finish(work: BondWork, task: _Task, loaded: Callable[[], Any]) -> BondOutcome:
    """Compute and write one bond; ``loaded`` gives its decoded inputs (or raises their error)."""
    bond_id = task.entry.id
    try:
        doc = work.compute(task.entry, loaded())
        summary = work.summarise(doc)
        try:
            write_json(task.target, {**doc, KEY: task.block})
        except OSError as exc:
            raise _WriteError(f"cannot write {task.target}: {exc.strerror or exc}") from None
    except _WriteError as exc:
        logger.warning("bond %s: %s", bond_id, exc)
        error = str(exc)
    except InputError as exc:
        logger.warning("bond %s: %s", bond_id, exc)
        error = str(exc)
    except Exception as exc:  # a bug on one bond must not lose the others' results
        logger.exception("bond %s: internal error", bond_id)
        error = f"internal error: {type(exc).__name__}: {exc}"
    else:
        return BondOutcome(bond_id, "done", task.target, summary, None)
    # No result file may outlive a failure: it would describe other inputs.
    _remove(task.target)
    return BondOutcome(bond_id, "failed", None, {}, error)


class _WriteError(Exception):
    """A result could not be written (full or read-only file system, a folder in the way)."""


def _remove(path: Path) -> None:
    try:
        path.unlink(missing_ok=True)
    except OSError as exc:  # e.g. a folder of that name: the write then fails and says so
        logger.warning("cannot remove %s: %s", path, exc.strerror)
