"""Local worker processes for image work: one numerical thread each, gone when the parent dies.

Every process pool of the workbench (grid detection, calibration rendering, the bond
executor) is made here, so they all share two rules:

- Each worker computes on one thread. With two workers on two cores, a BLAS or numba pool per
  worker only oversubscribes the cores (the dense correspondence multiply left OpenBLAS threads
  spinning). The thread counts are read when a library loads, so the pool uses the ``spawn``
  start method (a fresh interpreter that has not imported numpy yet) and starts its workers
  with the variables below set.
- A worker exits when its parent process dies, even by SIGKILL (Linux: ``PR_SET_PDEATHSIG``;
  elsewhere a thread watching the parent's pid), so a killed run leaves no orphans writing on.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator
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

_PR_SET_PDEATHSIG = 1
_WATCH_PERIOD_S = 0.5


def default_workers() -> int:
    """The number of cores this process may run on (at least 1)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


@contextmanager
def process_pool(workers: int) -> Iterator[ProcessPoolExecutor]:
    """A pool of ``workers`` fresh processes with one numerical thread each.

    The pool's workers are started with `ONE_THREAD_ENV` in their environment; the parent's
    own environment is restored when the pool closes.
    """
    saved = {k: os.environ.get(k) for k in ONE_THREAD_ENV}
    os.environ.update(ONE_THREAD_ENV)
    try:
        with ProcessPoolExecutor(
            max_workers=workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=init_worker,
            initargs=(os.getpid(),),
        ) as pool:
            yield pool
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def init_worker(parent_pid: int) -> None:
    """Pool initializer: one numerical thread, and exit when ``parent_pid`` is gone."""
    os.environ.update(ONE_THREAD_ENV)
    if "numba" in sys.modules:  # imported before the variables were set (not under spawn)
        sys.modules["numba"].set_num_threads(1)
    exit_with_parent(parent_pid)


def exit_with_parent(parent_pid: int) -> None:
    """Have this process end as soon as the process ``parent_pid`` (its parent) ends."""
    libc_name = ctypes.util.find_library("c") if sys.platform.startswith("linux") else None
    if libc_name is not None:
        libc = ctypes.CDLL(libc_name, use_errno=True)
        if libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0:
            # The parent may have died before the request was made: then no signal comes.
            if os.getppid() != parent_pid:
                os._exit(1)
            return
    threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True).start()


def _watch_parent(parent_pid: int) -> None:
    while os.getppid() == parent_pid:
        time.sleep(_WATCH_PERIOD_S)
    os._exit(1)
