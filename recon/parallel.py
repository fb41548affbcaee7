"""Local worker processes for image work: one numerical thread each, gone when the parent dies.

Every process pool of the workbench (grid detection, calibration rendering, the bond
executor) is made here, so they all share three rules:

- Workers are forked from one server process (multiprocessing's ``forkserver``), a fresh
  interpreter started once per run with the variables below in its environment, which imports
  the modules the work needs (``preload``) before it forks anything. Each worker so starts
  with numpy, numba, SciPy and OpenCV loaded and numba's compiler set up, instead of importing
  them again (about 1.2 s of CPU per worker, docs/benchmarks.md, issue 14); the server can be
  started early (`start_server`) so that this import runs beside the parent's own start-up.
  Unlike forking the parent (tried and reverted, e991e99), the server has run no work and
  started no thread, and its environment never changes after numba has read it.
- Each worker computes on one thread. With two workers on two cores, a BLAS or numba pool per
  worker only oversubscribes the cores (the dense correspondence multiply left OpenBLAS threads
  spinning). The libraries read their thread counts when they load, in the server, whose
  environment holds `ONE_THREAD_ENV`; the parent's own environment is left as it was.
- A worker exits when the process that made the pool dies, even by SIGKILL (Linux: a thread
  waiting on a pidfd of that process; elsewhere a thread polling its pid), so a killed run
  leaves no orphans writing on; the server then exits as soon as no process is left using it.
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.forkserver
import os
import select
import threading
import time
from collections.abc import Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager

ONE_THREAD_ENV = {
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "VECLIB_MAXIMUM_THREADS": "1",
    "NUMEXPR_NUM_THREADS": "1",
    "NUMBA_NUM_THREADS": "1",
}
"""Environment that holds numpy's BLAS, OpenMP and numba to one thread in a new process."""

_WATCH_PERIOD_S = 0.5


def default_workers() -> int:
    """The number of cores this process may run on (at least 1)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def start_server(preload: Iterable[str] = ()) -> None:
    """Start the server that pool workers are forked from, if it is not running yet.

    The server is a fresh interpreter with `ONE_THREAD_ENV` (and the rest of this process's
    environment as it is now) that imports the modules named in ``preload`` and then forks a
    worker for each request. Returns at once: the imports run in the server, beside whatever
    this process does next. A server already running (one per process) is kept as it is,
    with its own preload: the work's other modules are then imported by each worker.
    """
    context = multiprocessing.get_context("forkserver")
    saved = {k: os.environ.get(k) for k in ONE_THREAD_ENV}
    os.environ.update(ONE_THREAD_ENV)
    try:
        context.set_forkserver_preload(list(preload))
        multiprocessing.forkserver.ensure_running()
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


@contextmanager
def process_pool(workers: int, preload: Iterable[str] = ()) -> Iterator[ProcessPoolExecutor]:
    """A pool of ``workers`` processes with one numerical thread each, forked from the server.

    ``preload``: modules the work needs, imported once in the server (see `start_server`).
    """
    start_server(preload)
    with ProcessPoolExecutor(
        max_workers=workers,
        mp_context=multiprocessing.get_context("forkserver"),
        initializer=init_worker,
        initargs=(os.getpid(),),
    ) as pool:
        yield pool


def init_worker(parent_pid: int) -> None:
    """Pool initializer: exit when ``parent_pid`` (the process that made the pool) is gone.

    The one-thread environment is the server's; it is also set here so that anything the work
    starts (a subprocess) inherits it."""
    os.environ.update(ONE_THREAD_ENV)
    exit_with_parent(parent_pid)


def exit_with_parent(parent_pid: int) -> None:
    """Have this process end as soon as the process ``parent_pid`` ends (it may not be the
    direct parent: a pool's workers are the server's children)."""
    try:
        pidfd = os.pidfd_open(parent_pid)
    except ProcessLookupError:  # gone already
        os._exit(1)
    except (AttributeError, OSError):  # no pidfd here (not Linux 5.3+): poll the pid
        threading.Thread(target=_poll_parent, args=(parent_pid,), daemon=True).start()
        return
    threading.Thread(target=_wait_parent, args=(pidfd,), daemon=True).start()


def _wait_parent(pidfd: int) -> None:
    select.select([pidfd], [], [])  # a pidfd turns readable when its process has exited
    os._exit(1)


def _poll_parent(parent_pid: int) -> None:
    while True:
        try:
            os.kill(parent_pid, 0)
        except (ProcessLookupError, PermissionError):  # gone, or its pid reused by another user
            os._exit(1)
        time.sleep(_WATCH_PERIOD_S)
