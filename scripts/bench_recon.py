"""Benchmark detection and grasp planning on full-resolution bonds; print tables, write JSON.

Run from the repository root::

    python -m workbench synth D --n 40 --seed 7301
    PYTHONPATH=. .venv/bin/python -m scripts.bench_recon --dataset D [--literal-bonds N]
        [--drawn 10] [--no-cli | --cli-only] [--json bench.json]

With ``--dataset`` every bond of a ``dataset.json`` (FORMATS.md) is timed stage by stage, the
pixel size taken from its calibration: decoding both PNGs, the analysis of each view
(``preprocess``), `pair_fibers` (``pair``), `match_fibers` (``correspond``),
`reconstruct_fibers` (``reconstruct``), `plan_grasp` (``grasp``) and `detect_bond` plus
`plan_grasp` end to end (``total``, a second run). Each stage's tracemalloc peak is measured on
a further, untimed run (tracing slows Python code several-fold). Baselines measured in the same
run: the literal iterative threshold beside the fast one (on the first ``--literal-bonds``
bonds, all by default, both views, plus ``--drawn`` bonds of `workbench.synth.drawn`, which walk
more levels than the synthetic renderer's), and
the brute-force grasp search beside the pruned one at ``--brute-spacing-um`` on every
reconstructed bond. Then, unless ``--no-cli`` (and alone with ``--cli-only``), `bench_cli`
runs ``python -m workbench detect --dataset D`` in fresh interpreters on the same bonds beside
the decode floor (``cv2.imread`` of both PNGs of every bond): cold and warm numba cache, 1, 2
and the default workers (and 1 worker on one core, ``--no-prefetch``), the start-up before the
first image is opened, CPU time and peak RSS.

The script exits 1 if the fast and literal thresholds, or the pruned and brute-force searches,
disagree on any input. Without ``--dataset`` only the per-image stages run, on the drawn
bonds. Where the truth is known (drawn strokes, or a dataset's ``truth.json``
projected through its calibration), `stage_accuracy` scores each view's analysis; ``--variants
paper,ignore-small`` repeats the per-image stages per threshold variant; with two or more
variants and a dataset, `stage_cost` then times `detect_bond` plus `plan_grasp` of every
variant on every pair interleaved (the order rotating), and prints each variant's cost against
the first (ratio of the sums over the same pairs, wall and CPU, with and without decoding):
the figure for what a variant costs, which the variants' sequential blocks confound with the
machine's state while they run.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from scipy.spatial import KDTree

from grasp.params import GraspParams
from grasp.plan import plan_grasp
from grasp.search import DEFAULT_SPACING_UM, search_grasp, search_grasp_brute_force
from recon.analyse import ImageAnalysis, analyse_image, prepare_image
from recon.camera import project
from recon.correspond import match_fibers
from recon.detect import detect_bond
from recon.io.calib import Calibration, read_calib
from recon.io.dataset import read_dataset
from recon.io.images import read_image
from recon.io.jsonfile import write_json
from recon.io.truth import read_truth
from recon.pairing import pair_fibers
from recon.params import DetectConfig, PreprocessConfig
from recon.preprocess import threshold_fast, threshold_literal
from recon.reconstruct import reconstruct_fibers
from recon.types import Fibers3D
from workbench.synth.drawn import make_case

T = TypeVar("T")
REPO = Path(__file__).resolve().parent.parent
LEVEL_BINS = ((0, 9), (10, 24), (25, 49), (50, 255))  # levels walked by the literal loop, inclusive


@dataclass
class Frame:
    """One image to benchmark, and what the stages found on it."""

    name: str
    image: np.ndarray  # (H, W) uint8
    pixel_size_um: float
    truth_px: tuple[np.ndarray, ...] | None = None  # true fibres, each (K, 2) [u, v]
    legal: bool | None = None
    analysis: ImageAnalysis | None = None
    row: dict[str, Any] = field(default_factory=dict)


def _timed(fn: Callable[..., T], *args: Any, **kwargs: Any) -> tuple[float, T]:
    """Seconds one call takes, and its result."""
    start = time.perf_counter()
    out = fn(*args, **kwargs)
    return time.perf_counter() - start, out


def _peak_mb(fn: Callable[..., Any], *args: Any, **kwargs: Any) -> float:
    """Tracemalloc peak (MB) of one untimed call."""
    tracemalloc.start()
    try:
        fn(*args, **kwargs)
        return tracemalloc.get_traced_memory()[1] / 1e6
    finally:
        tracemalloc.stop()


def stage_threshold(frame: Frame, config: PreprocessConfig) -> dict[str, Any]:
    """Literal loop vs one-pass flood: times, levels walked, speed-up, identical output."""
    prepared = prepare_image(frame.image, config, pixel_size_um=frame.pixel_size_um)
    image, low_dn = prepared.walk, prepared.low_dn
    kwargs: dict[str, Any] = dict(
        low_dn=low_dn,
        diameter_px=config.D_px,
        variant=config.variant,
        arm_px=max(1, round(config.arm_um / frame.pixel_size_um)),
        margin_dn=config.margin_dn,
        level_fraction=config.level_fraction,
    )
    literal_s, literal = _timed(threshold_literal, image, **kwargs)
    fast_s, fast = _timed(threshold_fast, image, **kwargs)
    same = literal.threshold_dn == fast.threshold_dn and np.array_equal(literal.binary, fast.binary)
    return {
        "levels": literal.levels_walked,
        "thr_dn": fast.threshold_dn,
        "literal_s": literal_s,
        "fast_s": fast_s,
        "speedup": literal_s / fast_s,
        "same": same,
    }


def stage_analyse(frame: Frame, config: PreprocessConfig) -> dict[str, Any]:
    """The whole per-image analysis (steps 1-3a) with its step timings and traced peak."""
    wall, frame.analysis = _timed(
        analyse_image, frame.image, config, pixel_size_um=frame.pixel_size_um
    )
    t = frame.analysis.timings_s
    return {
        "reason": frame.analysis.reason or "legal",
        "background_s": t.get("background", 0.0),
        "threshold_s": t.get("threshold", 0.0),
        "skel+graph_s": t.get("thin", 0.0) + t.get("graph", 0.0) + t.get("sort", 0.0),
        "preprocess_s": wall,
        "preprocess_MB": _peak_mb(
            analyse_image, frame.image, config, pixel_size_um=frame.pixel_size_um
        ),
    }


def stage_accuracy(frame: Frame, config: PreprocessConfig) -> dict[str, Any]:
    """Score the analysis against the truth: agreement, centreline and end-point errors (px)."""
    if frame.truth_px is None or frame.analysis is None:
        return {}
    legal = frame.analysis.reason is None
    row: dict[str, Any] = {"agree": legal == frame.legal}
    bond = frame.analysis.bond
    if bond is None or not frame.legal:
        return row
    trees = [KDTree(_dense(t)) for t in frame.truth_px[:2]]
    errors = []
    for fibre in bond.fibers_px:
        there = [float(np.mean(tree.query(fibre)[0])) for tree in trees]
        k = int(np.argmin(there))
        back = float(np.mean(KDTree(fibre).query(_dense(frame.truth_px[k]))[0]))
        errors.append((there[k] + back) / 2)
    ends = np.array([t[[0, -1]] for t in frame.truth_px[:2]]).reshape(-1, 2)
    miss = np.min(np.linalg.norm(ends[:, None] - bond.end_points_px[None], axis=2), axis=1)
    row.update(err_px=float(np.mean(errors)), end_px=float(np.max(miss)))
    return row


def stage_stereo(
    c1: ImageAnalysis, c2: ImageAnalysis, calib: Calibration, config: DetectConfig
) -> tuple[dict[str, Any], Fibers3D | None]:
    """Seconds and traced peaks of pairing, correspondences and triangulation; the fibres."""
    if c1.bond is None or c2.bond is None:
        return {"stereo": "illegal view"}, None
    b1, b2 = c1.bond, c2.bond
    P1, P2 = calib.camera_pair(config.frame)
    pixel_um = calib.pixel_size_um()
    pair_args = (b1, b2, calib.t_c_px, config.pairing)
    row: dict[str, Any] = {}
    row["pair_s"], pairing = _timed(pair_fibers, *pair_args, pixel_size_um=pixel_um)
    row["pair_MB"] = _peak_mb(pair_fibers, *pair_args, pixel_size_um=pixel_um)
    if pairing.fibers_c2_px is None:
        return {**row, "stereo": "pairing"}, None
    corr_args = (b1.fibers_px, pairing.fibers_c2_px, P1, P2, config.correspond)
    corr_kw = dict(pixel_size_um=pixel_um, t_c_px=calib.t_c_px)
    row["correspond_s"], corr = _timed(match_fibers, *corr_args, **corr_kw)
    row["correspond_MB"] = _peak_mb(match_fibers, *corr_args, **corr_kw)
    if corr[0] is None or corr[1] is None:
        return {**row, "stereo": "correspondence"}, None
    rec_args = (corr[0], corr[1], P1, P2, config.reconstruct)
    rec_kw = dict(frame=config.frame, pixel_size_um=pixel_um)
    row["reconstruct_s"], fibers = _timed(reconstruct_fibers, *rec_args, **rec_kw)
    row["reconstruct_MB"] = _peak_mb(reconstruct_fibers, *rec_args, **rec_kw)
    return {**row, "stereo": "ok"}, fibers


def stage_grasp(
    fibers: Fibers3D, calib: Calibration, params: GraspParams, brute_spacing_um: float
) -> dict[str, Any]:
    """`plan_grasp`, the pruned search at 1 µm and, like for like, pruned vs brute force coarse.

    ``brute_agree`` is False when the pruned and brute-force searches differ in reason or optimum.
    """
    a, b, bond = fibers.fiber_a_um, fibers.fiber_b_um, fibers.bond_point_um
    row: dict[str, Any] = {}
    row["grasp_s"], plan = _timed(plan_grasp, fibers, params, calib)
    row["grasp_MB"] = _peak_mb(plan_grasp, fibers, params, calib)
    row["search_s"], _ = _timed(search_grasp, a, b, bond, params)
    coarse = brute_spacing_um
    row["search_coarse_s"], fast = _timed(search_grasp, a, b, bond, params, spacing_um=coarse)
    row["brute_coarse_s"], slow = _timed(
        search_grasp_brute_force, a, b, bond, params, spacing_um=coarse
    )
    totals = [o.choice.summed_distance_um if o.choice else np.nan for o in (fast, slow)]
    row["brute_agree"] = fast.reason == slow.reason and (
        fast.choice is None or abs(totals[0] - totals[1]) <= 1e-6
    )
    # Only bonds that get as far as Condition 5 make the brute force try triples.
    row["condition5"] = fast.reason in (None, "no-straight-combination")
    row["grasp"] = plan.reason or "graspable"
    return row


def stage_total(
    images: tuple[np.ndarray, np.ndarray],
    calib: Calibration,
    config: DetectConfig,
    preprocess: PreprocessConfig,
    params: GraspParams,
) -> dict[str, Any]:
    """`detect_bond` and, for a legal bond, `plan_grasp`, end to end: seconds and traced peak."""

    def run() -> None:
        detection = detect_bond(images[0], images[1], calib, config, preprocess)
        if detection.fibers is not None:
            plan_grasp(detection.fibers, params, calib)

    return {"total_s": _timed(run)[0], "total_MB": _peak_mb(run)}


def stage_cost(
    frames: list[Frame],
    decode_s: list[float],
    calib: Calibration,
    config: DetectConfig,
    variants: list[str],
    params: GraspParams,
    rounds: int = 2,
) -> dict[str, Any]:
    """Per-pair cost of each variant against the first, timed interleaved on the same pairs.

    The variants' own blocks above run one after the other, so a change in the machine's
    state between them (another process, the clock) shows as a difference between variants:
    on identical work (the same fibres into `match_fibers`) a quiet run once gave 24 % more
    to the second variant. Here every pair runs `detect_bond` and `plan_grasp` in every
    variant back to back, the order rotating from pair to pair and round to round, and the
    ratios are of the sums over the same pairs (a dataset's time), with and without the
    decoding of both PNGs (the same for every variant, measured once per pair); CPU seconds
    (`time.process_time`, this process's threads) beside the wall ones.
    """
    wall = {v: np.zeros(len(frames) // 2) for v in variants}
    cpu = {v: np.zeros(len(frames) // 2) for v in variants}
    for r in range(rounds):
        for k, (c1, c2) in enumerate(zip(frames[::2], frames[1::2], strict=True)):
            shift = (k + r) % len(variants)
            for name in variants[shift:] + variants[:shift]:
                preprocess = PRESETS[name]
                c0, t0 = time.process_time(), time.perf_counter()
                detection = detect_bond(c1.image, c2.image, calib, config, preprocess)
                if detection.fibers is not None:
                    plan_grasp(detection.fibers, params, calib)
                wall[name][k] += (time.perf_counter() - t0) / rounds
                cpu[name][k] += (time.process_time() - c0) / rounds
    decode = float(np.sum(decode_s))
    base = variants[0]
    print(f"\n### per-pair cost, interleaved ({len(frames) // 2} pairs x {rounds} rounds)")
    print(f"\n| variant | mean ms | median ms | CPU mean ms | vs {base} | vs {base}, CPU "
          f"| vs {base} with decoding |")  # fmt: skip
    print("| --- | --- | --- | --- | --- | --- | --- |")
    out: dict[str, Any] = {"decode_mean_ms": 1e3 * decode / max(len(decode_s), 1)}
    for name in variants:
        ratio = wall[name].sum() / wall[base].sum()
        ratio_cpu = cpu[name].sum() / cpu[base].sum()
        ratio_dec = (wall[name].sum() + decode) / (wall[base].sum() + decode)
        print(f"| {name} | {1e3 * wall[name].mean():.1f} | {1e3 * np.median(wall[name]):.1f} "
              f"| {1e3 * cpu[name].mean():.1f} | {ratio:.3f} | {ratio_cpu:.3f} "
              f"| {ratio_dec:.3f} |")  # fmt: skip
        out[name] = {
            "mean_ms": 1e3 * wall[name].mean(),
            "median_ms": 1e3 * float(np.median(wall[name])),
            "cpu_mean_ms": 1e3 * cpu[name].mean(),
            "ratio": ratio,
            "ratio_cpu": ratio_cpu,
            "ratio_with_decoding": ratio_dec,
        }
    return out


def drawn_frames(n: int, seed: int, scale: float) -> list[Frame]:
    """Legal bonds drawn by `workbench.synth.drawn`, seeded per frame, sensor noise 0.5-3 DN.

    Less noise leaves fewer fragments breaking off the edges, so the loop walks more levels.
    """
    frames = []
    noise = np.linspace(3.0, 0.5, n)
    for k, child in enumerate(np.random.SeedSequence(seed).spawn(n)):
        rng = np.random.default_rng(child)
        drawn = make_case("cross", rng, scale=scale, noise_dn=float(noise[k]))
        frames.append(
            Frame(f"drawn{k:02d}", drawn.image, drawn.pixel_size_um, drawn.strokes_px, True)
        )
    return frames


def dataset_frames(folder: Path, calib: Calibration) -> tuple[list[Frame], list[float]]:
    """Every C1 and C2 image of a dataset, in pairs (C1 then C2); seconds decoding each pair."""
    dataset = read_dataset(folder / "dataset.json")
    pixel_um = calib.pixel_size_um()
    frames, decode_s = [], []
    for bond in dataset.bonds:
        truth = read_truth(bond.truth) if bond.truth is not None else None
        start = time.perf_counter()
        images = [read_image(bond.images[c], size=calib.image_size) for c in ("C1", "C2")]
        decode_s.append(time.perf_counter() - start)
        for camera, image in zip(("C1", "C2"), images, strict=True):
            fibres = None
            if truth is not None and truth.frame in calib.P[camera]:
                P = calib.P[camera][truth.frame]
                fibres = tuple(project(P, f.centerline_um) for f in truth.fibers.values())
            legal = None if truth is None else truth.legal
            frames.append(Frame(f"{bond.id}/{camera}", image, pixel_um, fibres, legal))
    return frames, decode_s


# Runs the command from a small interpreter: Linux carries a parent's peak RSS over fork and
# exec into the child's, so a child of this large process would report at least its size. The
# children's ru_maxrss is the peak of the largest single descendant (the detect process or one
# of its workers), their CPU time the sum over all of them: the interpreter is a subreaper, so
# the pool's forkserver, which its parent never waits for, is reparented to it and reaped here
# with its workers' CPU (else a pool run's CPU seconds would be its parent's alone).
_CHILD_CODE = """
import ctypes, os, resource, subprocess, sys, time
ctypes.CDLL(None, use_errno=True).prctl(36, 1, 0, 0, 0)  # PR_SET_CHILD_SUBREAPER
start = time.perf_counter()
done = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
seconds = time.perf_counter() - start
while True:  # the orphans: they exit once the command has (their pipe to it closes)
    try:
        os.wait()
    except ChildProcessError:
        break
use = resource.getrusage(resource.RUSAGE_CHILDREN)
sys.stderr.write(done.stderr)
print(done.returncode, seconds, use.ru_maxrss, use.ru_utime + use.ru_stime, start)
"""

# Runs ``python -m workbench ARGS`` with an audit hook that writes the moment (perf_counter, one
# clock for all processes) the image argv[1] is first opened: the end of the start-up.
_FIRST_OPEN_CODE = """
import os, runpy, sys, time
target, opened = os.path.realpath(sys.argv[1]), []
def hook(event, args):
    if event == "open" and not opened and isinstance(args[0], (str, os.PathLike)):
        if os.fspath(args[0]).endswith(os.path.basename(target)):
            if os.path.realpath(args[0]) == target:
                opened.append(time.perf_counter())
                sys.stderr.write(f"first image opened at {opened[0]!r}\\n")
sys.addaudithook(hook)
sys.argv = ["workbench", *sys.argv[2:]]
runpy.run_module("workbench", run_name="__main__", alter_sys=True)
"""

# The floor: a fresh interpreter that only decodes both PNGs of every bond with cv2.imread.
_FLOOR_CODE = """
import sys
import cv2
from recon.io.dataset import read_dataset
for bond in read_dataset(sys.argv[1]).bonds:
    for camera in ("C1", "C2"):
        if cv2.imread(str(bond.images[camera]), cv2.IMREAD_UNCHANGED) is None:
            raise SystemExit(f"cannot decode {bond.images[camera]}")
"""


def _run_child(cmd: list[str], env: dict[str, str], cwd: Path) -> dict[str, Any]:
    """Wall seconds, exit code, largest peak RSS (MB), CPU seconds and stderr of one command.

    ``cwd`` is the checkout the command runs: ``python -m`` and ``-c`` put the working folder
    ahead of ``PYTHONPATH`` on the module path, so from any other checkout's folder they would
    import that checkout's code.
    """
    done = subprocess.run(
        [sys.executable, "-c", _CHILD_CODE, *cmd], env=env, capture_output=True, text=True, cwd=cwd
    )
    rc, seconds, rss_kb, cpu_s, start = done.stdout.split()[-5:]
    opened = [line for line in done.stderr.splitlines() if line.startswith("first image opened")]
    first = float(opened[0].split()[-1]) - float(start) if opened else None
    return {"s": float(seconds), "rc": int(rc), "max_rss_MB": int(rss_kb) / 1024,
            "cpu_s": float(cpu_s), "first_image_s": first, "stderr": done.stderr}  # fmt: skip


def _startup_dataset(dataset: Path, folder: Path) -> Path:
    """A one-bond dataset beside ``dataset``'s calibration whose images are empty files.

    ``detect`` on it does everything up to reading the first image (parsing, imports, reading
    the index and calibration, the resume check), fails that bond and writes its summary. The
    start-up is the moment it opens the first image (`_FIRST_OPEN_CODE`); the whole run also
    holds what a run in one process imports beside that read (the vision stack, which a
    failed read leaves unused).
    """
    source = read_dataset(dataset / "dataset.json")
    folder.mkdir(parents=True, exist_ok=True)
    for camera in ("C1", "C2"):
        (folder / f"{camera.lower()}.png").write_bytes(b"")
    index = {
        "format": "fiberbond-dataset/1",
        "name": "startup",
        "calib": str(source.calib.resolve()),
        "bonds": [{"id": "b0001", "images": {"C1": "c1.png", "C2": "c2.png"}}],
    }
    write_json(folder / "dataset.json", index)
    return folder


def _import_profile(stderr: str, top: int = 8) -> list[tuple[str, float]]:
    """The ``top`` heaviest modules imported at top level, cumulative seconds, from importtime."""
    heavy = []
    for line in stderr.splitlines():
        if not line.startswith("import time:") or "|" not in line:
            continue
        _, cumulative, name = line.split("|")
        if cumulative.strip().isdigit() and not name.startswith("  "):
            heavy.append((name.strip(), int(cumulative) / 1e6))
    return sorted(heavy, key=lambda item: -item[1])[:top]


def _detect_help(env: dict[str, str], code: Path) -> str:
    """``detect --help`` of the checkout ``code`` (which flags it takes)."""
    done = subprocess.run([sys.executable, "-m", "workbench", "detect", "--help"], env=env,
                          capture_output=True, text=True, cwd=code)  # fmt: skip
    return done.stdout


def bench_cli(dataset: Path, code: Path = REPO) -> dict[str, Any]:
    """``detect --dataset`` in fresh interpreters beside the decode floor, on the same bonds.

    Runs, in this order: the floor (``cv2.imread`` of both PNGs of every bond, one process);
    detect with an empty numba cache (cold, one worker); the start-up alone (see
    `_startup_dataset`: the time to its first image's open, and the whole run); detect warm
    with 1 worker, again with OpenBLAS held to one thread, on one core (``--no-prefetch``, when
    the checkout has it), with 2 workers and with the default; the start-up once
    more under ``-X importtime`` for its heaviest imports. Each with wall seconds, its ratio to
    the floor, CPU seconds of all its processes and the peak RSS of its largest process.
    ``code`` is the checkout whose ``python -m workbench`` runs (another one for a before and
    after in one session; each command runs in its checkout's folder); the floor always runs
    this one's reader.
    """
    dataset, code = dataset.resolve(), code.resolve()
    n_bonds = len(read_dataset(dataset / "dataset.json").bonds)
    out: dict[str, Any] = {"bonds": n_bonds, "code": str(code)}
    with tempfile.TemporaryDirectory(prefix="bench-cli-") as tmp:
        env = {**os.environ, "PYTHONPATH": str(code), "NUMBA_CACHE_DIR": f"{tmp}/numba"}
        floor_env = {**env, "PYTHONPATH": str(REPO)}
        flags = _detect_help(env, code)
        workers = "--workers" in flags
        out["workers_flag"] = workers
        detect = [sys.executable, "-m", "workbench", "detect", "--dataset", str(dataset), "--out"]
        one = ["--workers", "1"] if workers else []
        empty = _startup_dataset(dataset, Path(tmp) / "startup")
        startup = [sys.executable, "-c", _FIRST_OPEN_CODE, str(empty / "c1.png"), "detect",
                   "--dataset", str(empty), "--out", f"{tmp}/startup-out"]  # fmt: skip
        runs: dict[str, list[str]] = {
            "decode floor": [sys.executable, "-c", _FLOOR_CODE, str(dataset / "dataset.json")],
            # The cold run fills the empty cache directory that the later runs load from.
            "detect, cold cache, 1 worker": [*detect, f"{tmp}/cold", *one],
            "start-up": [*startup, *one],
            "detect, 1 worker": [*detect, f"{tmp}/w1", *one],
        }
        # The same with OpenBLAS held to one thread: equal CPU seconds mean no BLAS threads
        # spin beside the work (a dense matrix product once left them spinning).
        runs["detect, 1 worker, 1 BLAS thread"] = [*detect, f"{tmp}/b1", *one]
        if "--no-prefetch" in flags:
            # One worker on one core: no thread decoding the next bond beside the compute.
            runs["detect, 1 worker, one core"] = [*detect, f"{tmp}/c1", *one, "--no-prefetch"]
        if workers:
            runs["detect, 2 workers"] = [*detect, f"{tmp}/w2", "--workers", "2"]
            runs["detect, default workers"] = [*detect, f"{tmp}/wd"]
        blas1 = {**env, "OPENBLAS_NUM_THREADS": "1"}
        for name, cmd in runs.items():
            run_env = floor_env if name == "decode floor" else blas1 if "BLAS" in name else env
            run = _run_child(cmd, run_env, REPO if name == "decode floor" else code)
            expected = 1 if name == "start-up" else 0  # the empty images fail their bond
            if run["rc"] != expected:
                print(f"{name}: exit {run['rc']}: {run['stderr'].strip()[-500:]}")
            del run["stderr"]
            per = run["s"] / (1 if name == "start-up" else n_bonds)
            out[name] = {**run, "s_per_bond": per, "expected_rc": expected}
        profiled = _run_child([sys.executable, "-X", "importtime", "-m", "workbench",
                               *startup[4:], *one], env, code)  # fmt: skip
        out["import_profile"] = _import_profile(profiled["stderr"])
    return out


# "paper" is Sec. III.A's preprocessing (T = 30 on the image as it is): the baseline of "auto",
# the default (background grid, T = "auto"), measured in the same run.
PAPER = PreprocessConfig(T=30, background="none", defects_k_sigma=0.0, denoise_um=0.0)
PRESETS: dict[str, PreprocessConfig] = {
    "paper": PAPER,
    "auto": PreprocessConfig(),
    "ignore-small": dataclasses.replace(PAPER, variant="ignore-small"),
    "ignore-small-pure": dataclasses.replace(PAPER, variant="ignore-small", arm_um=1e9),
    "paper-margin5": dataclasses.replace(PAPER, margin_dn=5),
    "paper-W70": dataclasses.replace(PAPER, W_um=70.0),
    "paper-angle": dataclasses.replace(PAPER, gap_rule="angle"),
}


def main() -> int:
    parser = argparse.ArgumentParser(
        description="Benchmark detection and grasp planning on full-resolution bonds.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("--dataset", type=Path, default=None, help="dataset folder to read")
    parser.add_argument(
        "--literal-bonds",
        type=int,
        default=None,
        help="dataset bonds timed with the literal loop (default: all)",
    )
    parser.add_argument(
        "--drawn",
        type=int,
        default=10,
        help="drawn bonds (per-image stages; they walk more levels than the synthetic dataset's)",
    )
    parser.add_argument("--seed", type=int, default=2024, help="seed of the drawn bonds")
    parser.add_argument("--scale", type=float, default=1.0, help="scale of the drawn bonds")
    parser.add_argument(
        "--brute-spacing-um", type=float, default=5.0, help="resampling of pruned vs brute force"
    )
    parser.add_argument(
        "--variants",
        default="paper,auto",
        help=f"comma-separated presets of: {', '.join(PRESETS)}",
    )
    parser.add_argument("--no-cli", action="store_true", help="skip the detect subprocess runs")
    parser.add_argument(
        "--cli-only", action="store_true", help="only the detect subprocess runs (with --dataset)"
    )
    parser.add_argument(
        "--code", type=Path, default=REPO, help="checkout whose detect the subprocesses run"
    )
    parser.add_argument("--quiet", action="store_true", help="print the summaries only")
    parser.add_argument("--json", type=Path, default=None, help="also write the rows here")
    args = parser.parse_args()
    load_start = os.getloadavg()
    print(f"load average at start (1, 5, 15 min): {_load(load_start)}; {os.cpu_count()} CPUs")
    if args.cli_only and args.dataset:
        cli = bench_cli(args.dataset, args.code)
        _print_cli(cli)
        print(f"\nload average at end (1, 5, 15 min): {_load(os.getloadavg())}")
        if args.json:
            write_json(args.json, {"cli": cli, "load_start": load_start})
        return 0
    calib = read_calib(read_dataset(args.dataset / "dataset.json").calib) if args.dataset else None
    frames, decode_s = dataset_frames(args.dataset, calib) if args.dataset and calib else ([], [])
    drawn = drawn_frames(args.drawn, args.seed, args.scale) if args.drawn > 0 else []
    everything = frames + drawn
    if not everything:
        print("nothing to benchmark: give --dataset or --drawn N > 0")
        return 2
    # The first flood in a process loads numba's cache (or compiles): time it apart.
    first_s, _ = _timed(threshold_fast, everything[0].image)
    report: dict[str, Any] = {"first_flood_in_process_s": first_s, "load_start": load_start}
    n_literal = len(frames) // 2 if args.literal_bonds is None else args.literal_bonds
    literal_names = {f.name for f in frames[: 2 * n_literal]} | {f.name for f in drawn}
    size = "x".join(str(x) for x in everything[0].image.shape[::-1])
    print(f"{len(frames) // 2} dataset bonds, {len(drawn)} drawn bonds, {size} px; literal loop "
          f"on {n_literal} dataset bonds (both views) and every drawn bond")  # fmt: skip
    config, params = DetectConfig(), GraspParams()
    failed = False
    for name in args.variants.split(","):
        preprocess = PRESETS[name]
        for frame in everything:
            frame.row = {"image": frame.name}
            if frame.name in literal_names:
                frame.row.update(stage_threshold(frame, preprocess))
            frame.row.update(stage_analyse(frame, preprocess))
            frame.row.update(stage_accuracy(frame, preprocess))
        pairs = []
        if calib is not None:
            for k, (c1, c2) in enumerate(zip(frames[::2], frames[1::2], strict=True)):
                row: dict[str, Any] = {"bond": c1.name.split("/")[0], "decode_s": decode_s[k]}
                for cam, view in (("C1", c1), ("C2", c2)):
                    row[f"{cam}_s"] = view.row["preprocess_s"]
                row["preprocess_MB"] = max(c1.row["preprocess_MB"], c2.row["preprocess_MB"])
                if c1.analysis is not None and c2.analysis is not None:
                    columns, fibers = stage_stereo(c1.analysis, c2.analysis, calib, config)
                    row.update(columns)
                    if fibers is not None:
                        row.update(stage_grasp(fibers, calib, params, args.brute_spacing_um))
                row.update(stage_total((c1.image, c2.image), calib, config, preprocess, params))
                pairs.append(row)
        if not args.quiet:
            _print_rows([f.row for f in everything])
            if pairs:
                _print_rows(pairs)
        print(f"\n## variant {name}")
        summary = _threshold_table([f.row for f in everything])
        failed |= not summary.get("all_same", True)
        if pairs:
            summary.update(_stage_table(pairs, [f.row for f in frames]))
            summary.update(_grasp_table(pairs, args.brute_spacing_um))
            failed |= not summary["grasp_all_agree"]
        summary.update(_accuracy([f.row for f in (frames or drawn)]))
        print(json.dumps(summary))
        report[name] = {"summary": summary, "images": [f.row for f in everything], "pairs": pairs}
    names = args.variants.split(",")
    if calib is not None and frames and len(names) > 1:
        report["cost"] = stage_cost(frames, decode_s, calib, config, names, params)
    if args.dataset and not args.no_cli:
        report["cli"] = bench_cli(args.dataset, args.code)
        _print_cli(report["cli"])
    report["max_rss_MB"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    report["load_end"] = os.getloadavg()
    print(f"\nfirst flood in the process (numba cache load or compile): {first_s:.3f} s")
    print(f"max RSS of the benchmark process: {report['max_rss_MB']:.0f} MB")
    print(f"load average at end (1, 5, 15 min): {_load(report['load_end'])}")
    if args.json:
        write_json(args.json, report)
    if failed:
        print("FAILED: a fast path disagrees with its baseline (see above)")
    return 1 if failed else 0


def _stats_ms(values: list[float]) -> str:
    """``| n | median | p90 | max |`` of seconds, in ms."""
    v = 1e3 * np.asarray(values)
    return f"| {len(v)} | {np.median(v):.1f} | {np.percentile(v, 90):.1f} | {v.max():.1f} |"


def _stage_table(pairs: list[dict[str, Any]], views: list[dict[str, Any]]) -> dict[str, Any]:
    """Print the per-stage table (ms over bonds that reached the stage, peak MB); the medians."""
    print("\n| stage | n | median ms | p90 ms | max ms | median peak MB | max peak MB |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    stages = {
        "decode both PNGs": ("decode_s", None, pairs),
        "preprocess per view": ("preprocess_s", "preprocess_MB", views),
        "pair": ("pair_s", "pair_MB", pairs),
        "correspond": ("correspond_s", "correspond_MB", pairs),
        "reconstruct": ("reconstruct_s", "reconstruct_MB", pairs),
        "grasp (plan_grasp, 1 µm)": ("grasp_s", "grasp_MB", pairs),
        "total (detect_bond + plan_grasp)": ("total_s", "total_MB", pairs),
    }
    out: dict[str, Any] = {}
    for label, (key, mem, rows) in stages.items():
        values = [r[key] for r in rows if key in r]
        if not values:
            print(f"| {label} | 0 | | | | | |")
            continue
        peaks = [r[mem] for r in rows if mem in r] if mem else []
        memory = f" {np.median(peaks):.1f} | {max(peaks):.1f} |" if peaks else " | |"
        print(f"| {label} {_stats_ms(values)}{memory}")
        out[f"median_{key}"] = round(statistics.median(values), 4)
        out[f"p90_{key}"] = round(float(np.percentile(values, 90)), 4)
    median_total = out["median_total_s"]
    verdict = "met" if median_total < 1.0 else "MISSED"
    print(f"\ntarget under 1 s per pair end to end: median {median_total:.3f} s, {verdict}")
    return out


def _threshold_table(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Print the literal vs fast threshold by levels walked; the speed-ups and agreement."""
    timed = [r for r in rows if "speedup" in r]
    if not timed:
        return {}
    print("\n| levels walked | views | median literal ms | literal ms per level | median fast ms "
          "| median speed-up | min speed-up |")  # fmt: skip
    print("| --- | --- | --- | --- | --- | --- | --- |")
    out: dict[str, Any] = {}
    for low, high in LEVEL_BINS:
        group = [r for r in timed if low <= r["levels"] <= high]
        if not group:
            print(f"| {low}-{high} | 0 | | | | | |")
            continue
        lit = 1e3 * statistics.median(r["literal_s"] for r in group)
        fast = 1e3 * statistics.median(r["fast_s"] for r in group)
        speed = [r["speedup"] for r in group]
        # The loop labels once per level: its cost per level is the slope the speed-up rides.
        per = 1e3 * statistics.median(r["literal_s"] / (r["levels"] + 1) for r in group)
        print(f"| {low}-{high} | {len(group)} | {lit:.1f} | {per:.1f} | {fast:.1f} | "
              f"{statistics.median(speed):.1f}x | {min(speed):.1f}x |")  # fmt: skip
        out[f"min_speedup_levels_{low}_{high}"] = round(min(speed), 2)
    out["min_speedup"] = round(min(r["speedup"] for r in timed), 2)
    deep = [r["speedup"] for r in timed if r["levels"] >= 50]
    out["all_same"] = all(r["same"] for r in timed)
    never_slower = "met" if out["min_speedup"] >= 1 else "MISSED"
    print(f"\nnever slower: min speed-up {out['min_speedup']:.1f}x, {never_slower}")
    if deep:
        print(f"at least 20x where the loop walks >= 50 levels: min {min(deep):.1f}x over "
              f"{len(deep)} views, {'met' if min(deep) >= 20 else 'MISSED'}")  # fmt: skip
    else:
        print("no view walked 50 levels or more: the 20x target is untested (add --drawn)")
    print(f"fast and literal give the same level and mask on every view: {out['all_same']}")
    return out


def _grasp_table(pairs: list[dict[str, Any]], coarse_um: float) -> dict[str, Any]:
    """Print pruned vs brute-force grasp search on the reconstructed bonds; medians, agreement."""
    rows = [r for r in pairs if "grasp_s" in r]
    if not rows:
        print("\nno bond was reconstructed: no grasp figures")
        return {"grasp_all_agree": True}
    reached = [r for r in rows if r["condition5"]]
    graspable = sum(r["grasp"] == "graspable" for r in rows)
    print(f"\ngrasp search on {len(rows)} reconstructed bonds ({graspable} graspable, "
          f"{len(reached)} reach Condition 5)")  # fmt: skip
    print("\n| method | resampling | n | median ms | p90 ms | max ms |")
    print("| --- | --- | --- | --- | --- | --- |")
    methods = {
        "plan_grasp (search, turn, targets)": ("grasp_s", DEFAULT_SPACING_UM),
        "pruned search": ("search_s", DEFAULT_SPACING_UM),
        "pruned search ": ("search_coarse_s", coarse_um),
        "brute force, every triple": ("brute_coarse_s", coarse_um),
    }
    for label, (key, spacing) in methods.items():
        print(f"| {label.strip()} | {spacing:g} µm {_stats_ms([r[key] for r in rows])}")
    out: dict[str, Any] = {
        "median_search_s": round(statistics.median(r["search_s"] for r in rows), 4),
        "grasp_all_agree": all(r["brute_agree"] for r in rows),
    }
    if reached:
        ratio = [r["brute_coarse_s"] / r["search_coarse_s"] for r in reached]
        out["median_brute_speedup"] = round(statistics.median(ratio), 1)
        print(f"\nspeed-up of the pruned search over brute force at {coarse_um:g} µm where "
              f"Condition 5 is reached: median {statistics.median(ratio):.0f}x, "
              f"min {min(ratio):.0f}x")  # fmt: skip
    verdict = "met" if out["median_search_s"] < 0.05 else "MISSED"
    print(f"target under 50 ms per bond median (pruned, 1 µm): "
          f"{1e3 * out['median_search_s']:.1f} ms, {verdict}")  # fmt: skip
    print(f"pruned and brute force agree on every bond: {out['grasp_all_agree']}")
    return out


def _accuracy(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Agreement with the truth's legality and the centreline and end errors (px)."""
    out: dict[str, Any] = {}
    agree = [r["agree"] for r in rows if "agree" in r and isinstance(r["agree"], bool)]
    if agree:
        out["agreement"] = round(float(np.mean(agree)), 3)
    errors = [r["err_px"] for r in rows if "err_px" in r]
    if errors:
        ends = [r["end_px"] for r in rows if "end_px" in r]
        out["median_err_px"] = round(float(np.median(errors)), 3)
        out["p90_err_px"] = round(float(np.percentile(errors, 90)), 3)
        out["median_end_px"] = round(float(np.median(ends)), 2)
        out["p90_end_px"] = round(float(np.percentile(ends, 90)), 2)
    return out


def _print_cli(cli: dict[str, Any]) -> None:
    """Print the fresh-interpreter runs against the decode floor, and the four targets."""
    n = cli["bonds"]
    floor = cli["decode floor"]["s"]
    print(f"\n## detect --dataset in fresh interpreters, {n} bonds, against the decode floor")
    print(f"(detect from {cli['code']})")
    print("\n| run | wall s | x floor | CPU s | CPU / wall | s per bond | max RSS MB | exit |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    names = [k for k in cli if isinstance(cli[k], dict)]
    for name in names:
        run = cli[name]
        ok = "" if run["rc"] == run["expected_rc"] else " (unexpected)"
        print(f"| {name} | {run['s']:.2f} | {run['s'] / floor:.2f} | {run['cpu_s']:.1f} | "
              f"{run['cpu_s'] / run['s']:.2f} | {run['s_per_bond']:.3f} | "
              f"{run['max_rss_MB']:.0f} | {run['rc']}{ok} |")  # fmt: skip
    print("\nx floor: wall time over the floor's (cv2.imread of both PNGs of every bond, one "
          "process). CPU / wall above the worker count means threads spin beside the work. "
          "max RSS: the largest single process (detect or one worker). start-up: detect on one "
          "bond with empty images, the whole run; its start-up proper ends when it opens the "
          "first image. one core: --no-prefetch, no thread decoding the next bond beside the "
          "compute.")  # fmt: skip
    print("\nheaviest top-level imports of the start-up (cumulative s, under -X importtime):")
    for module, seconds in cli.get("import_profile", []):
        print(f"  {seconds:6.3f}  {module}")
    startup = cli["start-up"].get("first_image_s")
    if startup is None:
        print("\nstart-up: the first image was never opened (see the exit above)")
    else:
        print(
            f"\ntarget start-up before the first image <= 0.6 s: {startup:.2f} s to its open, "
            f"{'met' if startup <= 0.6 else 'MISSED'} (the whole one-bond run: "
            f"{cli['start-up']['s']:.2f} s)"
        )
    spin = cli["detect, 1 worker"]["cpu_s"] / cli["detect, 1 worker, 1 BLAS thread"]["cpu_s"]
    print(f"CPU seconds of 1 worker with default BLAS threads over 1 BLAS thread: {spin:.2f} "
          f"({'no' if spin < 1.1 else 'some'} BLAS threads spinning)")  # fmt: skip
    # Warm runs only: the cold one adds numba's compiler to the process.
    rss = max(cli[k]["max_rss_MB"] for k in names if k.startswith("detect") and "cold" not in k)
    print(
        f"target peak RSS per worker <= 350 MB: {rss:.0f} MB, {'met' if rss <= 350 else 'MISSED'}"
    )
    if not cli.get("workers_flag"):
        print(
            "detect has no --workers yet (the bond executor): no 2-worker or default runs, "
            "their targets untested"
        )
        return
    default = cli["detect, default workers"]["s"] / floor
    print(
        f"target default workers <= 1.6x the floor: {default:.2f}x, "
        f"{'met' if default <= 1.6 else 'MISSED'}"
    )
    two = cli["detect, 2 workers"]
    scale = cli["detect, 1 worker"]["s"] / two["s"]
    print(
        f"target 2 workers >= 1.8x as fast as 1: {scale:.2f}x, "
        f"{'met' if scale >= 1.8 else 'MISSED'} (1 worker with its decoding thread, "
        f"{cli['detect, 1 worker']['cpu_s'] / cli['detect, 1 worker']['s']:.2f} cores busy)"
    )
    if "detect, 1 worker, one core" in cli:
        core = cli["detect, 1 worker, one core"]
        print(
            f"2 workers against 1 worker on one core (--no-prefetch, "
            f"{core['cpu_s'] / core['s']:.2f} cores busy): {core['s'] / two['s']:.2f}x"
        )


def _load(load: tuple[float, float, float]) -> str:
    return ", ".join(f"{x:.2f}" for x in load)


def _dense(polyline: np.ndarray, step_px: float = 0.5) -> np.ndarray:
    """Resample a polyline (K, 2) at ``step_px`` so nearest-vertex distances are to the line."""
    seg = np.linalg.norm(np.diff(polyline, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.arange(0.0, arc[-1] + step_px, step_px).clip(max=arc[-1])
    return np.c_[np.interp(s, arc, polyline[:, 0]), np.interp(s, arc, polyline[:, 1])]


def _print_rows(rows: list[dict[str, Any]]) -> None:
    keys = list(dict.fromkeys(k for r in rows for k in r))
    cells = [[_fmt(r.get(k, "")) for k in keys] for r in rows]
    widths = [max(len(k), *(len(c[i]) for c in cells)) for i, k in enumerate(keys)]
    print()
    print("  ".join(k.rjust(w) for k, w in zip(keys, widths, strict=True)))
    for c in cells:
        print("  ".join(v.rjust(w) for v, w in zip(c, widths, strict=True)))


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.1f}" if value >= 10 else f"{value:.3f}"
    return str(value)


if __name__ == "__main__":
    raise SystemExit(main())
