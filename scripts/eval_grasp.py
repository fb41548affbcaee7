"""Evaluate plan_grasp on simulated reconstructions of synthetic bonds against their truth.

Each legal synthetic bond's true centrelines (frame N) are projected through the rig's exact
cameras, disturbed by smooth pixel noise along each fibre (correspondence errors of a stereo
reconstruction) and triangulated back; the plan made on that reconstruction is checked on the
truth. Reported: graspable agreement (plan vs the reference conditions on the truth) and grasp
validity (of plans called graspable, the share whose points lie within 15 µm of the true fibre
they claim, with the primaries on opposite sides of the true bond point and every condition
holding on the truth within 10 µm / 2 degrees).

    .venv/bin/python scripts/eval_grasp.py --bonds 60 --noise-px 0.3
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from grasp._testdata import simulate_reconstruction
from grasp.params import GraspParams
from grasp.plan import plan_grasp, reference_graspable
from grasp.validate import check_on_truth, match_fibers
from recon.types import Fibers3D
from workbench.synth.bond import bond_truth, make_bond
from workbench.synth.dataset import bond_generators, synth_rig


def main() -> int:
    parser = argparse.ArgumentParser(
        description=(__doc__ or "").splitlines()[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("--bonds", type=int, default=60, help="number of legal synthetic bonds")
    parser.add_argument("--seed", type=int, default=0, help="dataset seed (rig and bonds)")
    parser.add_argument("--noise-px", type=float, default=0.3, help="RMS pixel noise per view")
    args = parser.parse_args()
    rig = synth_rig(args.seed)
    calib = rig.calibration()
    params = GraspParams()
    agree = planned = valid = truth_graspable = 0
    times = []
    for k in range(args.bonds):
        geometry, noise = bond_generators(args.seed, k)
        truth = bond_truth(make_bond(geometry, rig, "legal"), rig)
        true_fibers = {name: truth.fibers[name].centerline_um for name in ("A", "B")}
        expected = reference_graspable(true_fibers["A"], true_fibers["B"], truth.bond_point_um)
        rec = {
            n: simulate_reconstruction(calib, f, noise, noise_px=args.noise_px)
            for n, f in true_fibers.items()
        }
        bond_point = simulate_reconstruction(
            calib, truth.bond_point_um[None], noise, noise_px=args.noise_px
        )[0]
        fibers = Fibers3D("N", rec["A"], rec["B"], bond_point)
        start = time.perf_counter()
        plan = plan_grasp(fibers, params, calib)
        times.append(1e3 * (time.perf_counter() - start))
        truth_graspable += expected
        agree += plan.graspable == expected
        if plan.graspable and plan.primary is not None and plan.secondary is not None:
            planned += 1
            claimed = match_fibers(rec, true_fibers)[str(plan.primary_fiber)]
            check = check_on_truth(
                plan.primary, plan.secondary, claimed, true_fibers, truth.bond_point_um, params
            )
            valid += check.valid
    print(
        f"{args.bonds} legal bonds, seed {args.seed}, {args.noise_px} px smooth noise, "
        f"Table I parameters; reference graspable on truth: {truth_graspable}\n"
    )
    print("| graspable agreement | plans graspable | grasp validity | grasp median ms | p90 ms |")
    print("| --- | --- | --- | --- | --- |")
    validity = f"{100 * valid / planned:.1f} % ({valid}/{planned})" if planned else "n/a"
    print(
        f"| {100 * agree / args.bonds:.1f} % ({agree}/{args.bonds}) | {planned} | {validity} "
        f"| {np.median(times):.1f} | {np.percentile(times, 90):.1f} |"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
