"""Evaluate the grasp plans of detected synthetic bonds against their truth.

Each legal synthetic bond is rendered at full resolution through the rig's exact cameras,
detected (`recon.detect.detect_bond`) and planned (`grasp.plan.plan_grasp`); with
``--source simulated`` the reconstruction is instead the true centrelines triangulated back from
projections disturbed by smooth pixel noise. Reported:

- graspable agreement: the plan's graspable (false where detection found the bond illegal)
  against the reference conditions on the true centrelines;
- grasp validity: of plans called graspable, the share whose points lie within 15 µm of the
  true fibre they claim, with the primaries on opposite sides of the true bond point and every
  condition holding on the truth within 10 µm / 2 degrees;
- turn prediction (detect source): for plans needing no centring, the bond is rendered again
  after the stage turn alpha and detected; the predicted points' distance to the re-detected
  fibres they claim, the re-planned points' distance to the predicted ones, and the re-planned
  turn (zero if the alignment held, about 180 degrees if the re-plan picks the secondary on the
  other arm of its fibre).

    .venv/bin/python scripts/eval_grasp.py --bonds 60
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

import numpy as np

from grasp._testdata import simulate_reconstruction
from grasp.params import GraspParams
from grasp.plan import GraspResult, plan_grasp, reference_graspable
from grasp.validate import check_on_truth
from recon.detect import detect_bond
from recon.io.calib import Calibration
from recon.params import DetectConfig, PreprocessConfig
from recon.polyline import match_to_truth, polyline_distance_um
from recon.types import Fibers3D
from workbench.synth.bond import SyntheticBond, bond_truth, make_bond
from workbench.synth.dataset import bond_generators, synth_rig
from workbench.synth.render import render_at_angle, render_pair
from workbench.synth.rig import SyntheticRig


@dataclass(frozen=True)
class _Outcome:
    expected: bool  # reference graspable on the truth
    detected: bool  # reconstruction legal
    plan: GraspResult | None
    valid: bool | None  # None unless the plan is graspable
    grasp_ms: float
    turn: tuple[float, float, float] | None  # prediction checks after the turn, see docstring


def _as_dict(fibers: Fibers3D) -> dict[str, np.ndarray]:
    return {"A": fibers.fiber_a_um, "B": fibers.fiber_b_um}


def _turn_check(
    bond: SyntheticBond,
    rig: SyntheticRig,
    calib: Calibration,
    plan: GraspResult,
    rng: np.random.Generator,
) -> tuple[float, float, float] | None:
    """Re-detect after the turn; (prediction-to-fibre µm, re-plan-to-prediction µm, α deg)."""
    if plan.alpha_rad is None or plan.primary_after is None or plan.secondary_after is None:
        return None
    c1, c2, _ = render_at_angle(bond, rig, rng, plan.alpha_rad)
    again = detect_bond(c1, c2, calib, DetectConfig(), PreprocessConfig())
    if again.fibers is None:
        return None
    after = _as_dict(again.fibers)
    on_a = polyline_distance_um(plan.primary_after, after["A"]).max()
    on_b = polyline_distance_um(plan.primary_after, after["B"]).max()
    sec = after["B"] if on_a <= on_b else after["A"]
    to_fiber = max(min(on_a, on_b), polyline_distance_um(plan.secondary_after, sec)[0])
    replanned = plan_grasp(again.fibers, GraspParams(), calib)
    if replanned.primary is None or replanned.secondary is None or replanned.alpha_rad is None:
        return (float(to_fiber), float("nan"), float("nan"))
    # Primaries unordered: a re-plan may pick the other arm for the secondary (then it turns
    # by about 180 degrees and swaps north and south).
    pairs = [replanned.primary, replanned.primary[::-1]]
    moved = max(
        min(np.linalg.norm(q - plan.primary_after, axis=1).max() for q in pairs),
        float(np.linalg.norm(replanned.secondary - plan.secondary_after)),
    )
    alpha_deg = np.rad2deg(replanned.alpha_rad)
    return (float(to_fiber), float(moved), float(alpha_deg))


def _evaluate(k: int, seed: int, rig: SyntheticRig, calib: Calibration, args) -> _Outcome:
    geometry, noise = bond_generators(seed, k)
    bond = make_bond(geometry, rig, "legal")
    truth = bond_truth(bond, rig)
    true_fibers = {name: truth.fibers[name].centerline_um for name in ("A", "B")}
    expected = reference_graspable(true_fibers["A"], true_fibers["B"], truth.bond_point_um)
    if args.source == "simulated":
        rec = {
            n: simulate_reconstruction(calib, f, noise, noise_px=args.noise_px)
            for n, f in true_fibers.items()
        }
        point = simulate_reconstruction(
            calib, truth.bond_point_um[None], noise, noise_px=args.noise_px
        )[0]
        fibers: Fibers3D | None = Fibers3D("N", rec["A"], rec["B"], point)
    else:
        c1, c2 = render_pair(bond, rig, noise)
        fibers = detect_bond(c1, c2, calib, DetectConfig(), PreprocessConfig()).fibers
    if fibers is None:
        return _Outcome(expected, False, None, None, 0.0, None)
    start = time.perf_counter()
    plan = plan_grasp(fibers, GraspParams(), calib)
    grasp_ms = 1e3 * (time.perf_counter() - start)
    if not plan.graspable or plan.primary is None or plan.secondary is None:
        return _Outcome(expected, True, plan, None, grasp_ms, None)
    claimed = match_to_truth(_as_dict(fibers), true_fibers).names[str(plan.primary_fiber)]
    check = check_on_truth(
        plan.primary, plan.secondary, claimed, true_fibers, truth.bond_point_um, GraspParams()
    )
    turn = None
    shift = plan.centring_shift_um
    if args.source == "detect" and shift is not None and not np.any(shift):
        turn = _turn_check(bond, rig, calib, plan, noise)
    return _Outcome(expected, True, plan, check.valid, grasp_ms, turn)


def main() -> int:
    parser = argparse.ArgumentParser(
        description=(__doc__ or "").splitlines()[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("--bonds", type=int, default=60, help="number of legal synthetic bonds")
    parser.add_argument("--seed", type=int, default=0, help="dataset seed (rig and bonds)")
    parser.add_argument(
        "--source",
        choices=("detect", "simulated"),
        default="detect",
        help="reconstruction: rendered and detected, or simulated from the truth",
    )
    parser.add_argument(
        "--noise-px", type=float, default=0.3, help="RMS pixel noise per view (simulated)"
    )
    args = parser.parse_args()
    rig = synth_rig(args.seed)
    calib = rig.calibration()
    outcomes = [_evaluate(k, args.seed, rig, calib, args) for k in range(args.bonds)]
    n = len(outcomes)
    agree = sum((o.plan is not None and o.plan.graspable) == o.expected for o in outcomes)
    planned = [o for o in outcomes if o.valid is not None]
    valid = sum(bool(o.valid) for o in planned)
    times = [o.grasp_ms for o in outcomes if o.plan is not None]
    source = (
        "rendered and detected"
        if args.source == "detect"
        else (f"simulated, {args.noise_px} px smooth noise")
    )
    print(f"{n} legal synthetic bonds, seed {args.seed}, {source}, Table I parameters")
    print(
        f"reference graspable on truth: {sum(o.expected for o in outcomes)}; "
        f"reconstructed: {sum(o.detected for o in outcomes)}\n"
    )
    print("| graspable agreement | plans graspable | grasp validity | grasp median ms | p90 ms |")
    print("| --- | --- | --- | --- | --- |")
    validity = f"{100 * valid / len(planned):.1f} % ({valid}/{len(planned)})" if planned else "n/a"
    timing = f"{np.median(times):.1f} | {np.percentile(times, 90):.1f}" if times else "n/a | n/a"
    print(f"| {100 * agree / n:.1f} % ({agree}/{n}) | {len(planned)} | {validity} | {timing} |")
    turns = np.array([o.turn for o in outcomes if o.turn is not None])
    if len(turns):
        flipped = np.abs(turns[:, 2]) > 90.0
        kept = turns[~flipped & ~np.isnan(turns[:, 1])]
        print(f"\nturn prediction on {len(turns)} re-detected bonds (median / max):")
        print(
            f"- predicted point to re-detected fibre, µm: {np.median(turns[:, 0]):.1f} / "
            f"{turns[:, 0].max():.1f}"
        )
        if len(kept):
            print(
                f"- re-planned point to predicted point, µm: {np.median(kept[:, 1]):.1f} / "
                f"{kept[:, 1].max():.1f}; re-planned turn, degrees: "
                f"{np.median(np.abs(kept[:, 2])):.2f} / {np.abs(kept[:, 2]).max():.2f}"
            )
        print(
            f"- re-plans choosing the secondary on the other arm (a further half turn): "
            f"{int(flipped.sum())} of {len(turns)}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
