"""Time the grasp search against the brute-force baseline on the same synthetic bonds.

Each bond is a legal bond of the synthetic generator (curly fibres of 1-4 mm, centrelines
2.5 µm apart), reconstructed in frame N by triangulating its projections disturbed by smooth
pixel noise (`grasp._testdata.simulate_reconstruction`). The pruned search runs at its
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

from grasp._testdata import simulate_reconstruction
from grasp.params import GraspParams
from grasp.plan import plan_grasp
from grasp.search import DEFAULT_SPACING_UM, search_grasp, search_grasp_brute_force
from recon.types import Fibers3D
from workbench.synth.bond import bond_truth, make_bond
from workbench.synth.dataset import bond_generators, synth_rig

T = TypeVar("T")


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
    parser.add_argument("--seed", type=int, default=0, help="dataset seed (rig and bonds)")
    parser.add_argument("--noise-px", type=float, default=0.3, help="RMS pixel noise per view")
    parser.add_argument(
        "--brute-spacing-um", type=float, default=5.0, help="resampling step of the comparison"
    )
    args = parser.parse_args()
    rig = synth_rig(args.seed)
    calib = rig.calibration()
    params = GraspParams()
    rows: dict[str, list[float]] = {"search": [], "plan": [], "search_coarse": [], "brute": []}
    graspable = 0
    searched: list[int] = []  # bonds whose coarse search reached Condition 5 (tried triples)
    for k in range(args.bonds):
        geometry, noise = bond_generators(args.seed, k)
        truth = bond_truth(make_bond(geometry, rig, "legal"), rig)
        a, b = (
            simulate_reconstruction(
                calib, truth.fibers[n].centerline_um, noise, noise_px=args.noise_px
            )
            for n in ("A", "B")
        )
        bond = simulate_reconstruction(
            calib, truth.bond_point_um[None], noise, noise_px=args.noise_px
        )[0]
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
        if fast.reason in (None, "no-straight-combination"):
            searched.append(len(rows["brute"]) - 1)
    print(
        f"{args.bonds} legal bonds ({graspable} graspable), seed {args.seed}, "
        f"{args.noise_px} px smooth noise, Table I parameters\n"
    )
    print("| method | resampling | median ms | p90 ms | median ms, Condition 5 reached |")
    print("| --- | --- | --- | --- | --- |")
    labels = {
        "search": ("pruned search", DEFAULT_SPACING_UM),
        "plan": ("plan_grasp (search, turn, targets)", DEFAULT_SPACING_UM),
        "search_coarse": ("pruned search", args.brute_spacing_um),
        "brute": ("brute force, every triple", args.brute_spacing_um),
    }
    for key, (label, spacing) in labels.items():
        times = np.asarray(rows[key])
        reached = f"{np.median(times[searched]):.1f}" if searched else "n/a"
        print(
            f"| {label} | {spacing:g} µm | {np.median(times):.1f} "
            f"| {np.percentile(times, 90):.1f} | {reached} |"
        )
    if searched:
        ratio = np.asarray(rows["brute"])[searched] / np.asarray(rows["search_coarse"])[searched]
        print(
            f"\nspeed-up of the pruned search over brute force at {args.brute_spacing_um:g} µm on "
            f"the {len(searched)} bonds that reach Condition 5: median {np.median(ratio):.0f}x, "
            f"p10 {np.percentile(ratio, 10):.0f}x, p90 {np.percentile(ratio, 90):.0f}x"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
