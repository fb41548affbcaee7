"""How `recon.parallel.process_pool` starts its workers: forked from a server that imported the
work's modules first, one numerical thread each, gone when the process that made the pool is
killed."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

REPO = Path(__file__).resolve().parents[2]
GONE_S = 30.0  # a poll's deadline, not a speed figure

# Run as a script in a fresh interpreter: the server is then started by this very pool (a test
# session's server may have been started earlier, with other modules), and ``probe`` lives in
# the script, which every worker imports by its path.
_SCRIPT = """
import json, os, sys, threading, time
from recon.parallel import ONE_THREAD_ENV, process_pool

def probe():
    preloaded = {m: m in sys.modules for m in ("recon.edt", "scipy.spatial", "numba")}
    import numba
    import numpy as np

    a = np.random.default_rng(0).random((600, 600))
    for _ in range(3):
        a = a @ a.T / 600
    return {
        "pid": os.getpid(), "ppid": os.getppid(), "preloaded": preloaded,
        # threads not started by Python (BLAS, OpenMP, numba pools): none
        "native_threads": len(os.listdir("/proc/self/task")) - threading.active_count(),
        "env": {k: os.environ.get(k) for k in ONE_THREAD_ENV},
        "numba_threads": numba.config.NUMBA_NUM_THREADS, "sum": float(a.sum()),
    }

if __name__ == "__main__":
    import numpy as np

    a = np.random.default_rng(0).random((600, 600))
    for _ in range(3):
        a = a @ a.T / 600
    with process_pool(2, ("recon.edt", "recon._jit_ready")) as pool:
        if sys.argv[1] == "hang":
            pids = {pool.submit(os.getpid).result() for _ in range(8)}
            print(json.dumps(sorted(pids)), flush=True)
            pool.submit(time.sleep, 600).result()
        seen = [f.result() for f in [pool.submit(probe) for _ in range(4)]]
    print(json.dumps({
        "pid": os.getpid(), "seen": seen, "sum": float(a.sum()),
        "env": {k: os.environ.get(k) for k in ONE_THREAD_ENV},
        "imported_here": "recon.edt" in sys.modules,
        "native_threads": len(os.listdir("/proc/self/task")) - threading.active_count(),
    }))
"""


def _start(tmp_path, mode):
    script = tmp_path / "pool_script.py"
    script.write_text(_SCRIPT)
    return subprocess.Popen(
        [sys.executable, str(script), mode], cwd=REPO, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True,
        env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin",
             "NUMBA_CACHE_DIR": os.environ.get("NUMBA_CACHE_DIR", str(REPO / ".numba_cache"))},
    )  # fmt: skip


@pytest.mark.skipif(not os.path.isdir("/proc/self/task"), reason="needs Linux /proc")
def test_workers_fork_from_a_server_with_the_modules_loaded_and_run_one_thread(tmp_path):
    proc = _start(tmp_path, "probe")
    out, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err
    report = json.loads(out)
    assert report["native_threads"] > 0  # the parent's BLAS has a thread per core
    assert not report["imported_here"]  # the parent imported none of the preloaded modules
    assert set(report["env"].values()) == {None}  # nor was its environment changed
    servers = {worker["ppid"] for worker in report["seen"]}
    assert len(servers) == 1 and report["pid"] not in servers  # the workers' parent: the server
    assert len({worker["pid"] for worker in report["seen"]}) >= 1
    for worker in report["seen"]:
        assert worker["preloaded"] == {"recon.edt": True, "scipy.spatial": True, "numba": True}
        assert worker["native_threads"] == 0  # BLAS started no threads of its own
        assert worker["env"] == {
            "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
            "VECLIB_MAXIMUM_THREADS": "1", "NUMEXPR_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1",
        }  # fmt: skip
        assert worker["numba_threads"] == 1
        assert worker["sum"] == pytest.approx(report["sum"], rel=1e-12)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="pidfd watch: Linux")
def test_workers_and_server_exit_when_the_pool_s_process_is_killed(tmp_path):
    proc = _start(tmp_path, "hang")
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert line, proc.stderr.read() if proc.stderr else ""
        workers = [psutil.Process(pid) for pid in json.loads(line)]
        everything = psutil.Process(proc.pid).children(recursive=True)
        assert {w.pid for w in workers} <= {p.pid for p in everything}
        assert len(everything) >= len(workers) + 1  # the server (and the resource tracker)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        start = time.monotonic()
        _, alive = psutil.wait_procs(everything, timeout=GONE_S)
        assert not alive, f"orphaned: {alive} after {time.monotonic() - start:.1f} s"
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate()  # and close the pipes
