"""Runs killed with SIGKILL: the workers go with their parent, and a re-run loses and redoes
nothing (scripts/kill_resume.py does the 20-kill version)."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from workbench.synth.dataset import synth_dataset

REPO = Path(__file__).resolve().parents[2]
FIND_WORKERS_S = 300.0  # deadlines of polls, not speed figures
WORKERS_GONE_S = 30.0


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("ds") / "ds"
    synth_dataset(out, n=3, seed=21, scale=0.3, cases=("legal", "triple", "legal"))
    return out


def _env():
    return {**os.environ, "PYTHONPATH": str(REPO)}


def test_detect_killed_at_random_moments_resumes_to_the_uninterrupted_results(dataset, tmp_path):
    run = subprocess.run(
        [sys.executable, str(REPO / "scripts" / "kill_resume.py"), str(dataset), "--kills", "3",
         "--seed", "7", "--workers", "2", "--work", str(tmp_path)],
        capture_output=True, text=True, env=_env(),
    )  # fmt: skip
    assert run.returncode == 0, run.stdout + run.stderr
    rows = [line.split() for line in run.stdout.splitlines() if line[:5].strip().isdigit()]
    assert len(rows) == 3
    for row in rows:
        # gone, partial ok, resumed ok, none redone, temporaries gone
        assert row[-5:] == ["True"] * 5, run.stdout
    assert "all checks passed" in run.stdout


def test_pipeline_workers_exit_when_the_parent_is_killed(dataset, tmp_path):
    proc = subprocess.Popen(
        [sys.executable, "-m", "workbench", "pipeline", str(dataset), "--out",
         str(tmp_path / "out"), "--workers", "2"],
        env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    parent = psutil.Process(proc.pid)
    workers: list[psutil.Process] = []
    everything: list[psutil.Process] = []
    deadline = time.monotonic() + FIND_WORKERS_S
    try:
        # Wait for the pool rendering the calibration sequence: two workers at work.
        while len(workers) < 2 and time.monotonic() < deadline and proc.poll() is None:
            workers = [c for c in parent.children(recursive=True) if _is_pool_worker(c)]
            time.sleep(0.05)
        assert len(workers) >= 2, "the pipeline started no pool"
        everything = parent.children(recursive=True)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        _, alive = psutil.wait_procs(everything, timeout=WORKERS_GONE_S)
        assert not alive, f"orphaned: {alive}"
    finally:  # leave nothing running, whatever failed
        if proc.poll() is None:
            everything += parent.children(recursive=True)
            proc.kill()
            proc.wait()
        for p in everything:
            if p.is_running():
                p.kill()


def _is_pool_worker(process):
    """A pool worker: a child of the server workers fork from (`recon.parallel`), not that
    server itself or multiprocessing's resource tracker."""
    try:
        parent = process.parent()
        return parent is not None and "multiprocessing.forkserver" in " ".join(parent.cmdline())
    except psutil.Error:  # gone meanwhile
        return False
