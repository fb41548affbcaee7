"""Dataset runs through the bond executor: pool and Dask runs equal a serial one, per-bond
resume, one numerical thread per worker, and outputs that cannot be written."""

import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from recon.parallel import ONE_THREAD_ENV, default_workers, process_pool
from workbench.cli import main
from workbench.detect_stage import DetectWork
from workbench.executor import MAX_CHUNK, chunk_sizes
from workbench.synth.dataset import synth_dataset

CASES = ("legal", "triple", "legal", "border", "separate")
REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """Five small bonds of several cases (a third-scale rig)."""
    out = tmp_path_factory.mktemp("ds") / "ds"
    synth_dataset(out, n=5, seed=11, scale=0.3, cases=CASES)
    return out


@pytest.fixture(scope="module")
def serial(dataset, tmp_path_factory):
    """One uninterrupted serial run, in this process."""
    out = tmp_path_factory.mktemp("serial") / "out"
    assert _detect(dataset, out, "--workers", "1") == 0
    return out


def _detect(dataset, out, *extra):
    return main(["detect", "--dataset", str(dataset), "--out", str(out), *map(str, extra)])


def _without_timings(path):
    doc = json.loads(path.read_text())
    doc.pop("timing_s", None)
    doc.pop("seconds", None)
    doc.pop("resumed", None)
    return doc


def assert_same_results(a, b):
    """Every file of two detection folders equal in every field but the timings."""
    names = sorted(p.name for p in a.iterdir())
    assert names == sorted(p.name for p in b.iterdir())
    assert names == [f"b000{i}.json" for i in range(1, 6)] + ["summary.json"]
    for name in names:
        assert _without_timings(a / name) == _without_timings(b / name), name


def test_a_process_pool_gives_the_serial_results(dataset, serial, tmp_path):
    out = tmp_path / "pool"
    assert _detect(dataset, out, "--workers", "2") == 0
    assert_same_results(serial, out)
    doc = json.loads((out / "b0001.json").read_text())
    block = doc["provenance"]
    assert block["stage"] == "detect" and block["code"].startswith("sha256:")
    assert set(block["inputs"]) == {"C1", "C2", "calib"}
    assert block["inputs"]["C1"]["path"] == str((dataset / "b0001" / "c1.png").resolve())
    assert block["params"]["T"] == doc["params"]["T"] and block["params"]["d_a_um"] == 500.0


def test_workers_compiling_into_an_empty_numba_cache_give_the_serial_results(
    dataset, serial, tmp_path
):
    """A fresh clone: the pool's workers compile every kernel (forked workers once failed here
    when numba's thread count changed after its import, e991e99)."""
    cache, out = tmp_path / "numba", tmp_path / "out"
    run = subprocess.run(
        [sys.executable, "-m", "workbench", "detect", "--dataset", str(dataset), "--out",
         str(out), "--workers", "2"],
        capture_output=True, text=True,
        env={**os.environ, "PYTHONPATH": str(REPO), "NUMBA_CACHE_DIR": str(cache)},
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert "5 bonds" in run.stdout and "0 errors" in run.stdout
    assert_same_results(serial, out)
    assert list(cache.rglob("*.nbi"))  # compiled here, into the empty cache


def test_a_dask_local_cluster_gives_the_serial_results(dataset, serial, tmp_path):
    out = tmp_path / "dask"
    assert _detect(dataset, out, "--workers", "2", "--scheduler", "local") == 0
    assert_same_results(serial, out)


def test_workers_of_the_local_cluster_allocate_as_the_pool_s_do(dataset, serial, tmp_path, caplog):
    from dask.distributed import Client, LocalCluster

    from workbench.executor import _malloc_trim_threshold, local_cluster

    with local_cluster(1, preload=("workbench.detection",)) as ours, Client(ours) as client:
        env = next(iter(client.run(lambda: dict(os.environ)).values()))
        assert "MALLOC_TRIM_THRESHOLD_" not in env
        assert {k: env.get(k) for k in ONE_THREAD_ENV} == ONE_THREAD_ENV
        # No statistical profiler on the worker's event loop, the work's module imported
        # before any task arrived.
        state = next(iter(client.run(_worker_state).values()))
        assert state == {"profiling": False, "preloaded": True}
    # A cluster started with Dask's defaults (as `dask worker` does) trims memory at 64 KiB:
    # the run still gives the serial results, and says how to start the workers instead.
    with LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=":0") as theirs:
        with Client(theirs) as client:
            assert set(client.run(_malloc_trim_threshold).values()) == {"65536"}
        out = tmp_path / "tcp"
        assert _detect(dataset, out, "--scheduler", theirs.scheduler_address) == 0
    assert_same_results(serial, out)
    warned = [r.getMessage() for r in caplog.records if "MALLOC_TRIM_THRESHOLD_" in r.getMessage()]
    assert len(warned) == 1 and "1 of 1 Dask workers" in warned[0]
    assert "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_: null" in warned[0]


def _worker_state(dask_worker):
    """Whether a Dask worker profiles its tasks, and has imported the detection's module."""
    return {
        "profiling": "profile" in dask_worker.periodic_callbacks,
        "preloaded": "workbench.detection" in sys.modules,
    }


def test_without_prefetch_each_bond_decodes_on_the_calling_thread(dataset, tmp_path):
    from recon.io.calib import read_calib
    from recon.io.dataset import read_dataset
    from workbench.executor import run_bonds

    data = tmp_path / "ds"
    shutil.copytree(dataset, data)
    c1 = data / "b0002" / "c1.png"
    c1.write_bytes(c1.read_bytes()[:2000])  # truncated mid-stream
    bonds = read_dataset(data / "dataset.json").bonds
    work = _ThreadRecordingWork(read_calib(data / "calib.json"), *_detect_configs())
    runs = {}
    for prefetch in (True, False):
        _LOADED_ON.clear()
        out = tmp_path / f"prefetch_{prefetch}"
        outcomes = run_bonds(work, bonds, out, stage="detect", inputs=lambda e: e.images,
                             params={}, workers=1, prefetch=prefetch)  # fmt: skip
        assert [o.status for o in outcomes] == ["done", "failed", "done", "done", "done"]
        assert "c1.png" in (outcomes[1].error or "")
        runs[prefetch] = (list(_LOADED_ON), out)
    here = threading.current_thread().name
    assert runs[False][0] == [here] * 5
    assert here not in runs[True][0] and len(runs[True][0]) == 5  # on the reader thread
    for bond in ("b0001", "b0003", "b0004", "b0005"):
        a, b = (_without_timings(runs[p][1] / f"{bond}.json") for p in (True, False))
        assert a == b, bond


_LOADED_ON: list[str] = []


def _detect_configs():
    from recon.params import DetectConfig, PreprocessConfig

    return DetectConfig(), PreprocessConfig(), None


class _ThreadRecordingWork(DetectWork):
    """The detection's work, noting the thread each bond's images are decoded on."""

    def load(self, entry):
        _LOADED_ON.append(threading.current_thread().name)
        return super().load(entry)


def _stamps(out):
    return {p.name: p.stat().st_mtime_ns for p in out.glob("b*.json")}


def test_current_results_are_kept_and_changed_inputs_redone(dataset, serial, tmp_path, capsys):
    data = tmp_path / "ds"
    shutil.copytree(dataset, data)
    out = tmp_path / "out"
    assert _detect(data, out, "--workers", "1") == 0
    first = _stamps(out)
    capsys.readouterr()
    assert _detect(data, out, "--workers", "2") == 0
    assert "5 kept from an earlier run" in capsys.readouterr().out
    assert _stamps(out) == first  # nothing redone
    assert json.loads((out / "summary.json").read_text())["resumed"] == 5
    # A new image for one bond: only that bond is redone.
    image = data / "b0003" / "c2.png"
    image.write_bytes(image.read_bytes())
    os.utime(image, ns=(first["b0003.json"] + 10**9,) * 2)
    assert _detect(data, out, "--workers", "1") == 0
    again = _stamps(out)
    assert {k for k in first if again[k] != first[k]} == {"b0003.json"}
    # Other parameters: every bond is redone, with them in its result and provenance.
    assert _detect(data, out, "--workers", "1", "--T", "28") == 0
    changed = _stamps(out)
    assert all(changed[k] != again[k] for k in again)
    doc = json.loads((out / "b0001.json").read_text())
    assert doc["params"]["T"] == 28 and doc["provenance"]["params"]["T"] == 28
    # --overwrite redoes current results too.
    assert _detect(data, out, "--workers", "1", "--T", "28", "--overwrite") == 0
    assert all(_stamps(out)[k] != changed[k] for k in changed)


def test_results_of_bonds_not_in_the_dataset_are_removed(dataset, serial, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(serial, out)
    foreign = json.loads((out / "b0001.json").read_text())
    (out / "b0099.json").write_text(json.dumps(foreign))  # made by this stage for another set
    (out / "notes.json").write_text('{"mine": true}')  # not ours: kept
    assert _detect(dataset, out, "--workers", "1") == 0
    assert not (out / "b0099.json").exists()
    assert json.loads((out / "notes.json").read_text()) == {"mine": True}
    (out / "notes.json").unlink()
    assert_same_results(serial, out)


def test_the_temporary_of_a_write_a_kill_cut_short_is_removed_and_never_read(
    dataset, serial, tmp_path
):
    """SIGKILL between the atomic write's mkstemp and its rename leaves an empty hidden file."""
    out = tmp_path / "out"
    shutil.copytree(serial, out)
    (out / "b0002.json").unlink()
    leftover = out / ".b0002.json.k1ll3d.tmp.json"
    leftover.write_bytes(b"")
    kept = _stamps(out)
    assert _detect(dataset, out, "--workers", "1") == 0
    assert not leftover.exists()
    assert {k for k, stamp in _stamps(out).items() if kept.get(k) != stamp} == {"b0002.json"}
    assert_same_results(serial, out)


def _threads_after_a_matrix_product():
    """Threads not started by Python (BLAS, OpenMP) after a product, and the environment."""
    import threading

    import numpy as np

    a = np.random.default_rng(0).random((600, 600))
    for _ in range(3):
        a = a @ a.T / 600
    native = len(os.listdir("/proc/self/task")) - threading.active_count()
    return native, {k: os.environ.get(k) for k in ONE_THREAD_ENV}


@pytest.mark.skipif(
    not os.path.isdir("/proc/self/task") or default_workers() < 2,
    reason="needs Linux /proc and two cores (else BLAS runs one thread anyway)",
)
def test_pool_workers_compute_on_one_thread():
    before = {k: os.environ.get(k) for k in ONE_THREAD_ENV}
    with process_pool(2) as pool:
        threads, env = pool.submit(_threads_after_a_matrix_product).result()
    assert env == ONE_THREAD_ENV
    assert threads == 0  # BLAS started no threads of its own
    assert {k: os.environ.get(k) for k in ONE_THREAD_ENV} == before  # the parent's restored
    # The same in a fresh process without the limits: BLAS runs a thread per core.
    plain = {k: v for k, v in os.environ.items() if k not in ONE_THREAD_ENV}
    code = (
        "import os, numpy as np; a = np.ones((600, 600)); a @ a; "
        "print(len(os.listdir('/proc/self/task')))"
    )
    run = subprocess.run([sys.executable, "-c", code], env=plain, capture_output=True, text=True)
    assert int(run.stdout) > 1


def _one_error_line(err):
    lines = err.strip().splitlines()
    assert len(lines) == 1, err  # one line, no traceback
    return lines[0]


def test_an_out_that_is_a_file_or_cannot_be_made_is_exit_2_before_any_work(
    dataset, tmp_path, capsys
):
    a_file = tmp_path / "taken"
    a_file.write_text("mine")
    for out, says in ((a_file, "is a file, not a folder"), (a_file / "sub", "cannot make")):
        assert _detect(dataset, out, "--workers", "1") == 2
        line = _one_error_line(capsys.readouterr().err)
        assert line.startswith("fiberbond detect: error: ") and says in line and str(out) in line
    assert a_file.read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["taken"]


@pytest.fixture
def read_only_fs(tmp_path):
    """A read-only tmpfs mounted for the test (needs root; skipped where mounting is refused)."""
    mount = tmp_path / "ro"
    mount.mkdir()
    made = subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=1m", "tmpfs", str(mount)],
                          capture_output=True)  # fmt: skip
    if made.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {made.stderr.decode().strip()}")
    try:
        yield mount
    finally:
        subprocess.run(["umount", str(mount)], check=True)


def test_a_read_only_out_is_exit_2_before_any_work(dataset, read_only_fs, capsys):
    assert _detect(dataset, read_only_fs, "--workers", "1") == 2
    line = _one_error_line(capsys.readouterr().err)
    assert "cannot write in this folder: Read-only file system" in line


def test_a_result_that_cannot_be_written_is_that_bonds_error(dataset, serial, tmp_path, capsys):
    out = tmp_path / "out"
    (out / "b0002.json").mkdir(parents=True)  # a folder where the result must go
    (out / "b0002.json" / "keep").write_text("x")
    assert _detect(dataset, out, "--workers", "2") == 1
    err = capsys.readouterr().err
    assert "bond b0002: cannot write" in err and "b0002.json: Is a directory" in err
    summary = json.loads((out / "summary.json").read_text())
    assert list(summary["errors"]) == ["b0002"]
    for i in (1, 3, 4, 5):
        name = f"b000{i}.json"
        assert _without_timings(out / name) == _without_timings(serial / name)


def test_a_file_system_that_refuses_writes_loses_only_those_bonds(dataset, tmp_path):
    """File-size limit (RLIMIT_FSIZE): writes above 20 kB fail as on a full disk."""
    out = tmp_path / "out"

    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))

    run = subprocess.run(
        [sys.executable, "-m", "workbench", "detect", "--dataset", str(dataset), "--out",
         str(out), "--workers", "2"],
        preexec_fn=limit, capture_output=True, text=True,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )  # fmt: skip
    assert run.returncode == 1, run.stderr
    assert "Traceback" not in run.stderr
    summary = json.loads((out / "summary.json").read_text())
    written = {p.stem for p in out.glob("b*.json")}
    assert written and summary["errors"]  # small results fit, large ones do not
    assert written | set(summary["errors"]) == {f"b000{i}" for i in range(1, 6)}
    assert not written & set(summary["errors"])
    for message in summary["errors"].values():
        assert message.startswith("cannot write") and "File too large" in message
    assert all((out / f"{bond}.json").stat().st_size < 20_000 for bond in written)
    assert not list(out.glob(".*tmp*"))  # no half-written temporary files left


def test_progress_hears_of_each_bond_that_runs_and_not_of_resumed_ones(dataset, tmp_path):
    from recon.io.calib import read_calib
    from recon.io.dataset import read_dataset
    from recon.params import DetectConfig, PreprocessConfig
    from workbench.detect_stage import DetectWork
    from workbench.executor import run_bonds

    bonds = read_dataset(dataset / "dataset.json").bonds
    work = DetectWork(read_calib(dataset / "calib.json"), DetectConfig(), PreprocessConfig(), None)
    out = tmp_path / "out"
    heard = []

    def run():
        heard.clear()
        return run_bonds(
            work, bonds, out, stage="detect", inputs=lambda e: e.images, params={}, workers=1,
            progress=lambda outcome, done, to_run: heard.append((outcome.id, done, to_run)),
        )  # fmt: skip

    assert [o.status for o in run()] == ["done"] * 5
    assert heard == [(b.id, k, 5) for k, b in enumerate(bonds, start=1)]
    (out / "b0003.json").unlink()
    assert [o.status for o in run()] == ["resumed"] * 2 + ["done"] + ["resumed"] * 2
    assert heard == [("b0003", 1, 1)]


@pytest.mark.parametrize("n_workers", [1, 2, 3, 4])
def test_chunks_cover_every_bond_once_and_shrink_to_single_bonds(n_workers):
    for n_tasks in range(1, 400):
        sizes = chunk_sizes(n_tasks, n_workers)
        assert sum(sizes) == n_tasks
        assert sizes == sorted(sizes, reverse=True)
        assert max(sizes) <= MAX_CHUNK
        assert sizes[-min(n_tasks, n_workers) :] == [1] * min(n_tasks, n_workers)
        # Chunks taken in order by whichever worker is free first: the workers finish
        # within one bond of each other (bonds of equal cost).
        finish = [0] * n_workers
        for size in sizes:
            finish[finish.index(min(finish))] += size
        assert max(finish) - min(finish) <= 1
