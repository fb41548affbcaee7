"""Local worker processes for image work: one numerical thread each, gone when the parent dies.

Every process pool of the workbench (grid detection, calibration rendering, the bond
executor) is made here, so they all share two rules:

- Each worker computes on one thread. With two workers on two cores, a BLAS or numba pool per
  worker only oversubscribes the cores (the dense correspondence multiply left OpenBLAS threads
  spinning). Workers start with the variables below set, and hold the BLAS and OpenMP pools
  they inherit to one thread at run time (threadpoolctl; the variables are read only when a
  library loads).
- On Linux a pool started from a process with no other Python thread, and with no compiled
  library loaded beyond those of detection and the study (`FORK_SAFE`, checked by the tests),
  forks its workers: they inherit the imported libraries and loaded numba kernels instead of
  importing them again (``spawn`` redid about 0.9 s of imports in each worker:
  docs/benchmarks.md, issue 14). Anything else spawns fresh interpreters: a fork copies no
  other thread, so a lock another thread holds stays held, and libraries with threads or
  signal handlers of their own (pycolmap, VTK, Open3D) have died in forked workers.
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
            mp_context=multiprocessing.get_context(start_method()),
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


FORK_SAFE = frozenset(
    {"PIL", "charset_normalizer", "cv2", "kiwisolver", "llvmlite", "matplotlib", "numba",
     "numpy", "pyarrow", "scipy", "skimage", "yaml"}
)  # fmt: skip
"""Packages whose compiled modules may be loaded in a process that forks its workers."""


def start_method() -> str:
    """How `process_pool` starts its workers here and now: ``fork`` or ``spawn`` (see above)."""
    if not sys.platform.startswith("linux") or threading.active_count() > 1:
        return "spawn"
    return "fork" if compiled_packages() <= FORK_SAFE else "spawn"


def compiled_packages() -> set[str]:
    """The installed packages (top-level names) whose compiled modules this process has loaded.

    Only modules under a ``site-packages`` or ``dist-packages`` folder count: the
    interpreter's own extension modules are not a package's."""
    packages = set()
    for module in list(sys.modules.values()):
        path = getattr(module, "__file__", None) or ""
        _, site, rest = path.partition("-packages/")
        if site and ".so" in rest:
            packages.add(rest.split("/")[0])
    return packages


def init_worker(parent_pid: int) -> None:
    """Pool initializer: one numerical thread, and exit when ``parent_pid`` is gone."""
    os.environ.update(ONE_THREAD_ENV)
    if "numba" in sys.modules:  # imported before the variables were set (a forked worker)
        sys.modules["numba"].set_num_threads(1)
    if "numpy" in sys.modules or "cv2" in sys.modules:  # their BLAS pools are already sized
        from threadpoolctl import threadpool_limits

        threadpool_limits(1)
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
