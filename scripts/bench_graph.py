"""Benchmark the skeleton graph: the compiled kernel, its Python reference and skan's Skeleton.

Run from the repository root::

    PYTHONPATH=. .venv/bin/python -m scripts.bench_graph --dataset D [--bonds 12]

Every view of the first ``--bonds`` bonds is analysed as `detect` does and thinned again from
its cleaned mask (`thin` of `ImageAnalysis.binary`, the graph's input). On those skeletons it
times, best of three passes, `skeleton_graph` compiled and in Python (and checks that they give
the same nodes, edges, paths and lengths), and ``skan.csr.Skeleton`` (construction only, after
one warm-up call whose time, mostly numba compiling skan's kernels, is printed apart). skan's
graph is not ours (it keeps every junction pixel as a node and has no pruning), so its path
count is compared with our unpruned graph's. Exits 1 if compiled and Python graphs differ.
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from recon.analyse import analyse_image
from recon.io.calib import read_calib
from recon.io.dataset import read_dataset
from recon.io.images import read_image
from recon.params import PreprocessConfig
from recon.skeleton import SkeletonGraph, skeleton_graph, thin


def _skeletons(folder: Path, n_bonds: int) -> tuple[list[np.ndarray], float]:
    """The thinned skeletons of the first bonds' views, and the spur length in px."""
    dataset = read_dataset(folder / "dataset.json")
    calib = read_calib(dataset.calib)
    config = PreprocessConfig()
    pixel_um = calib.pixel_size_um()
    out = []
    for bond in dataset.bonds[:n_bonds]:
        for camera in ("C1", "C2"):
            analysis = analyse_image(
                read_image(bond.images[camera]), config, pixel_size_um=pixel_um
            )
            if analysis.graph is not None:
                out.append(thin(analysis.binary, method=config.thinning))
    return out, config.spur_um / pixel_um


def _best_ms(fn: Callable[[np.ndarray], object], skeletons: list[np.ndarray]) -> float:
    """Best of three passes over all skeletons, ms per skeleton."""
    best = np.inf
    for _ in range(3):
        start = time.perf_counter()
        for skel in skeletons:
            fn(skel)
        best = min(best, time.perf_counter() - start)
    return 1e3 * best / len(skeletons)


def _same(a: SkeletonGraph, b: SkeletonGraph) -> bool:
    return (
        np.array_equal(a.nodes_px, b.nodes_px)
        and np.array_equal(a.edges, b.edges)
        and len(a.paths_px) == len(b.paths_px)
        and all(np.array_equal(p, q) for p, q in zip(a.paths_px, b.paths_px, strict=True))
        and np.array_equal(a.lengths_px, b.lengths_px)
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", type=Path, required=True, help="dataset folder")
    parser.add_argument("--bonds", type=int, default=12, help="bonds whose views are used")
    args = parser.parse_args()
    print(f"load average at start (1, 5, 15 min): {os.getloadavg()}")
    skeletons, spur_px = _skeletons(args.dataset, args.bonds)
    pixels = np.mean([s.sum() for s in skeletons])
    size = "x".join(map(str, skeletons[0].shape[::-1]))
    print(f"{len(skeletons)} skeletons of {size} px, {pixels:.0f} skeleton pixels on average")

    start = time.perf_counter()
    from skan.csr import Skeleton

    skan_import_s = time.perf_counter() - start
    start = time.perf_counter()
    Skeleton(skeletons[0])
    skan_first_s = time.perf_counter() - start
    skeleton_graph(skeletons[0], spur_px=spur_px)  # loads the compiled kernel from the cache

    compiled = [skeleton_graph(s, spur_px=spur_px) for s in skeletons]
    python = [skeleton_graph(s, spur_px=spur_px, method="python") for s in skeletons]
    identical = all(_same(a, b) for a, b in zip(compiled, python, strict=True))
    unpruned = [len(skeleton_graph(s, spur_px=0.0).edges) for s in skeletons]
    skan_paths = [Skeleton(s).n_paths for s in skeletons]
    rows = {
        "skeleton_graph, compiled (recon/_graph.py)": _best_ms(
            lambda s: skeleton_graph(s, spur_px=spur_px), skeletons
        ),
        "skeleton_graph, Python reference": _best_ms(
            lambda s: skeleton_graph(s, spur_px=spur_px, method="python"), skeletons
        ),
        "skan.csr.Skeleton (graph only, no pruning)": _best_ms(Skeleton, skeletons),
    }
    print("\n| graph of one skeleton | ms per view (best of 3) |")
    print("| --- | --- |")
    for name, ms in rows.items():
        print(f"| {name} | {ms:.1f} |")
    print(f"\nskan: import {skan_import_s:.2f} s, first Skeleton in the process "
          f"{skan_first_s:.2f} s (numba compiles its kernels anew in every process)")  # fmt: skip
    differ = sum(a != b for a, b in zip(skan_paths, unpruned, strict=True))
    print(f"skan's path count differs from our unpruned graph's on {differ} of "
          f"{len(skeletons)} views (it keeps every junction pixel as a node)")  # fmt: skip
    print(f"compiled and Python graphs identical on every view: {identical}")
    print(f"load average at end (1, 5, 15 min): {os.getloadavg()}")
    return 0 if identical else 1


if __name__ == "__main__":
    raise SystemExit(main())
