"""``validate DATASET --out DIR``: the run on every bond, a table, a summary against the paper."""

from __future__ import annotations

import argparse
from pathlib import Path

from workbench.cli import HelpFormatter
from workbench.cli.run import add_planning_arguments, planning_params, run_config


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``validate`` subcommand."""
    parser = subparsers.add_parser(
        "validate",
        help="run the grasp-and-break sequence on every bond of a dataset; table and summary",
        description="Run the sequence on every bond that has a truth.json (on the simulated "
        "platform), write DIR/runs/<id>/log.jsonl, print a table (outcome, time per phase, "
        "jaw errors from the logs, measured against simulated bond strength) and write "
        "DIR/summary.json.",
        formatter_class=HelpFormatter,
    )
    parser.add_argument("dataset", type=Path, metavar="DATASET", help="folder of dataset.json")
    parser.add_argument("--out", type=Path, required=True, help="folder for runs and summary")
    parser.add_argument(
        "--rig", type=Path, default=None, help="rig TOML of real hardware (default: simulated)"
    )
    parser.add_argument(
        "--motion", choices=("safe", "axis-by-axis"), default="safe", help="gripper motion order"
    )
    parser.add_argument(
        "--no-fuse-depth",
        dest="fuse_depth",
        action="store_false",
        help="target heights from the re-detection alone (default: the mean of both detections' "
        "heights of each grasp point, docs/runs.md)",
    )
    add_planning_arguments(parser)
    parser.add_argument("--seed", type=int, default=0, help="seed of the simulation")
    parser.set_defaults(run=_run)


def _run(args: argparse.Namespace) -> int:
    from workbench.simrig.session import SimSettings
    from workbench.validate import JAW_TOLERANCE_UM, PAPER, validate

    if args.rig is not None:
        print(
            "fiberbond validate: error: hardware runs need camera adapters and a force channel "
            "(docs/rig.md, Cameras); only the simulated platform is available: omit --rig"
        )
        return 2
    sim = SimSettings(seed=args.seed)
    rows, summary = validate(
        args.dataset,
        args.out,
        motion=args.motion,
        fuse_depth=args.fuse_depth,
        sim=sim,
        grasp=planning_params(args, sim),
        regrip_attempts=run_config(args).regrip_attempts,
    )
    print("| bond | outcome | closings | test s | jaw error N, S, W µm | strength mN (simulated) "
          "| why |")  # fmt: skip
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        test = "" if r.test_s is None else f"{r.test_s:.2f}"
        jaws = "" if r.jaw_error_um is None else ", ".join(
            f"{r.jaw_error_um[g]:.1f}" for g in "NSW"
        )  # fmt: skip
        strength = "" if r.strength_mN is None else f"{r.strength_mN:.3f}"
        true = "" if r.true_strength_mN is None else f" ({r.true_strength_mN:.3f})"
        why = r.cause if r.outcome != "ungraspable" else r.detail
        closings = " -> ".join(a["outcome"] for a in r.attempts)
        if r.regripped:  # the retried bonds: re-gripped after a slip, pre-loaded by it
            closings = f"**re-gripped**: {closings}"
            strength += f" [pre-loaded to {r.preload_mN:.3f} mN by the slip]"
            if r.strength_flagged:
                strength += " FLAGGED: beyond 5 %"
        print(f"| {r.bond} | {r.outcome} | {closings} | {test} | {jaws} | {strength}{true} "
              f"| {why} |")  # fmt: skip
    s = summary
    rate = s["success_rate_graspable"]
    time_s = s["median_time_per_test_s"]
    print()
    plan = s["planning"]
    print(f"planning: turn {plan['turn']}, jaw tolerance {plan['jaw_tolerance_deg']:.1f} deg, "
          f"choosing by {plan['objective']}")  # fmt: skip
    print(f"bonds {s['n_bonds']}, judged graspable {s['n_graspable']}, broken {s['n_broken']}")
    print(f"graspable on their true fibres (paper's conditions): {s['n_truly_graspable']}, "
          f"judged ungraspable by the run: {s['n_truly_graspable_turned_away']}")  # fmt: skip
    if rate is not None:
        print(f"success on graspable bonds: {100 * rate:.0f} % "
              f"(paper {100 * PAPER['success_rate_graspable']:.0f} %), at the first closing "
              f"{100 * s['first_attempt_success_rate']:.0f} % (the paper's protocol); re-grips "
              f"allowed {s['regrip_attempts']}, bonds re-gripped {s['n_regripped']}")  # fmt: skip
    if time_s is not None:
        print(f"median time per test ({args.motion}): {time_s:.2f} s (paper 10-15 s)")
    if s["no_slip_chance_mean"] is not None:
        print(f"success the contact model allows at these grips (mean chance of no slip): "
              f"{100 * s['no_slip_chance_mean']:.0f} %")  # fmt: skip
    if s["jaws_within_15um_rate"] is not None:
        print(f"runs with every jaw within {JAW_TOLERANCE_UM:.0f} µm of its fibre: "
              f"{100 * s['jaws_within_15um_rate']:.0f} %")  # fmt: skip
    if s["strength_rel_error_max"] is not None:
        print(f"bond strength, measured against simulated: max error "
              f"{100 * s['strength_rel_error_max']:.1f} %")  # fmt: skip
    if s["strength_flagged"]:
        print(f"re-gripped bonds whose strength is more than 5 % off: "
              f"{', '.join(s['strength_flagged'])}")  # fmt: skip
    if s["worst_jaw_error_um"] is not None:
        w = s["worst_jaw_error_um"]
        print(f"worst jaw error per run: median {w['median']:.1f} µm, 95th percentile "
              f"{w['p95']:.1f} µm, max {w['max']:.1f} µm")  # fmt: skip
    if s["calibration_error"] is not None:
        c = s["calibration_error"]
        print(f"run calibrations: matrices {c['matrix_rms_px_median']:.3f} px RMS from the truth "
              f"(median; max {c['matrix_rms_px_max']:.3f}), stage axis within "
              f"{c['axis_point_error_um_max'] or 0.0:.2f} µm")  # fmt: skip
    print(f"summary: {args.out / 'summary.json'}")
    return 0
