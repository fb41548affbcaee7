"""Time the grasp search against the brute-force baseline on the same synthetic bonds.

Each bond is two fibres of 1-4 mm sampled 5 µm apart (the reconstruction's resolution), with
optional Gaussian jitter standing in for triangulation noise. The pruned search runs at its
default resampling step (1 µm) and, like for like with the brute force, at the coarser
``--brute-spacing-um``; the brute force tries every triple, so it is only affordable coarse.
Both must find the same optimum; the script fails if they do not.

    .venv/bin/python scripts/bench_grasp.py --bonds 40
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np

from grasp._testdata import random_fibers
from grasp.params import GraspParams
from grasp.plan import plan_grasp
from grasp.search import DEFAULT_SPACING_UM, search_grasp, search_grasp_brute_force
from recon.types import Fibers3D
from workbench.synth.rig import random_rig

T = TypeVar("T")


def _jittered(fibers: Fibers3D, rng: np.random.Generator, noise_um: float) -> Fibers3D:
    return Fibers3D(
        frame=fibers.frame,
        fiber_a_um=fibers.fiber_a_um + rng.normal(0, noise_um, fibers.fiber_a_um.shape),
        fiber_b_um=fibers.fiber_b_um + rng.normal(0, noise_um, fibers.fiber_b_um.shape),
        bond_point_um=fibers.bond_point_um,
    )


def _time_ms(fn: Callable[..., T], *args: Any, **kwargs: Any) -> tuple[float, T]:
    start = time.perf_counter()
    out = fn(*args, **kwargs)
    return 1e3 * (time.perf_counter() - start), out


def main() -> int:
    parser = argparse.ArgumentParser(
        description=(__doc__ or "").splitlines()[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("--bonds", type=int, default=40, help="number of synthetic bonds")
    parser.add_argument("--seed", type=int, default=0, help="random seed of the bonds")
    parser.add_argument("--noise-um", type=float, default=0.5, help="jitter on every vertex, µm")
    parser.add_argument(
        "--brute-spacing-um", type=float, default=5.0, help="resampling step of the comparison"
    )
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    rig = random_rig(rng)
    calib = rig.calibration()
    n_from_stage = np.linalg.inv(rig.stage_from_frame["N"])
    params = GraspParams()
    rows: dict[str, list[float]] = {"search": [], "plan": [], "search_coarse": [], "brute": []}
    graspable = 0
    for _ in range(args.bonds):
        stage = _jittered(random_fibers(rng), rng, args.noise_um)
        a = stage.fiber_a_um @ n_from_stage[:3, :3].T + n_from_stage[:3, 3]
        b = stage.fiber_b_um @ n_from_stage[:3, :3].T + n_from_stage[:3, 3]
        bond = n_from_stage[:3, :3] @ stage.bond_point_um + n_from_stage[:3, 3]
        fibers = Fibers3D(frame="N", fiber_a_um=a, fiber_b_um=b, bond_point_um=bond)
        ms, out = _time_ms(search_grasp, a, b, bond, params)
        rows["search"].append(ms)
        rows["plan"].append(_time_ms(plan_grasp, fibers, params, calib)[0])
        coarse = args.brute_spacing_um
        ms, fast = _time_ms(search_grasp, a, b, bond, params, spacing_um=coarse)
        rows["search_coarse"].append(ms)
        ms, slow = _time_ms(search_grasp_brute_force, a, b, bond, params, spacing_um=coarse)
        rows["brute"].append(ms)
        totals = [o.choice.summed_distance_um if o.choice else np.nan for o in (fast, slow)]
        if fast.reason != slow.reason or abs(totals[0] - totals[1]) > 1e-6:
            print("pruned search and brute force disagree on a bond: a bug")
            return 1
        graspable += out.choice is not None
    print(
        f"{args.bonds} bonds ({graspable} graspable), seed {args.seed}, "
        f"jitter {args.noise_um} µm, Table I parameters\n"
    )
    print("| method | resampling | median ms | p90 ms | speed-up (median) |")
    print("| --- | --- | --- | --- | --- |")
    brute_median = float(np.median(rows["brute"]))
    labels = {
        "search": ("pruned search", DEFAULT_SPACING_UM),
        "plan": ("plan_grasp (search, turn, targets)", DEFAULT_SPACING_UM),
        "search_coarse": ("pruned search", args.brute_spacing_um),
        "brute": ("brute force, every triple", args.brute_spacing_um),
    }
    for key, (label, spacing) in labels.items():
        times = np.asarray(rows[key])
        median = float(np.median(times))
        speed = f"{brute_median / median:.0f}x" if key == "search_coarse" else ""
        print(
            f"| {label} | {spacing:g} µm | {median:.1f} | {np.percentile(times, 90):.1f} "
            f"| {speed} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
