"""How `recon.parallel.process_pool` starts its workers: forked from a process with no other
thread and only fork-safe compiled packages (inheriting its imports), spawned otherwise; one
numerical thread either way."""

import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import pytest

from recon.parallel import start_method

REPO = Path(__file__).resolve().parents[2]
LINUX = sys.platform.startswith("linux")

# Run in a fresh interpreter, so no thread of the test session is around. ``probe`` lives in
# ``__main__``: only a forked worker (which shares it) can run it, a spawned one cannot.
_FORKED_POOL = textwrap.dedent(
    """
    import json, os, sys
    import numpy as np
    import recon.edt  # imported by the parent only
    from recon.parallel import ONE_THREAD_ENV, process_pool, start_method

    def probe():
        from threadpoolctl import threadpool_info

        a = np.random.default_rng(0).random((600, 600))
        for _ in range(3):
            a = a @ a.T / 600
        return {
            "inherited": "recon.edt" in sys.modules,
            "blas_threads": [pool["num_threads"] for pool in threadpool_info()],
            "env": all(os.environ.get(k) == v for k, v in ONE_THREAD_ENV.items()),
            "sum": float(a.sum()),
        }

    a = np.random.default_rng(0).random((600, 600))
    for _ in range(3):
        a = a @ a.T / 600
    method = start_method()
    with process_pool(2) as pool:
        seen = [pool.submit(probe).result() for _ in range(2)]
    from threadpoolctl import threadpool_info

    parent = [pool["num_threads"] for pool in threadpool_info()]
    print(json.dumps({"method": method, "seen": seen, "sum": float(a.sum()), "parent": parent}))
    """
)


@pytest.mark.skipif(not LINUX, reason="workers are forked on Linux only")
def test_a_pool_from_a_single_thread_forks_workers_that_inherit_and_run_one_thread():
    import json

    run = subprocess.run(
        [sys.executable, "-c", _FORKED_POOL], cwd=REPO, capture_output=True, text=True,
        env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"},
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    report = json.loads(run.stdout)
    assert report["method"] == "fork"
    assert max(report["parent"]) > 1  # the parent's BLAS was loaded with a thread per core
    for worker in report["seen"]:
        assert worker["inherited"]  # the parent's imports came along, none were redone
        assert worker["blas_threads"] and set(worker["blas_threads"]) == {1}
        assert worker["env"]
        assert worker["sum"] == pytest.approx(report["sum"], rel=1e-12)


@pytest.mark.skipif(not LINUX, reason="workers are forked on Linux only")
def test_a_process_with_a_library_not_known_to_survive_a_fork_spawns():
    code = (
        "import workbench.detection; from recon.parallel import start_method as m; a = m(); "
        "import pycolmap; print(a, m())"
    )
    run = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True,
        env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"},
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert run.stdout.split() == ["fork", "spawn"]


def test_a_pool_started_beside_another_thread_spawns():
    release = threading.Event()
    other = threading.Thread(target=release.wait, daemon=True)
    other.start()
    try:
        assert start_method() == "spawn"
    finally:
        release.set()
        other.join()
