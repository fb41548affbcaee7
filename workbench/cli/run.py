"""``run --dataset DIR --bond ID --out RUN``: one scripted rig run (simulated platform)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING

from workbench.cli import HelpFormatter

if TYPE_CHECKING:
    from grasp.params import GraspParams
    from workbench.run import RunConfig
    from workbench.simrig.session import SimSettings


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``run`` subcommand."""
    parser = subparsers.add_parser(
        "run",
        help="run the grasp-and-break sequence on one bond (simulated platform)",
        description="Detect the bond, turn the stage as result.json's stage_move says, detect "
        "again and re-plan, move the grippers to their targets, close them together and pull "
        "the west gripper 1 mm; every step goes to RUN/log.jsonl (docs/formats.md). Without "
        "--rig the platform is simulated around the dataset's calib.json and the bond's "
        "truth.json.",
        formatter_class=HelpFormatter,
    )
    parser.add_argument("--dataset", type=Path, required=True, help="folder of dataset.json")
    parser.add_argument("--bond", required=True, help="the bond's id")
    parser.add_argument("--out", type=Path, required=True, help="the run's folder (new)")
    parser.add_argument(
        "--rig",
        type=Path,
        default=None,
        help="rig TOML of real hardware (default: the simulated platform)",
    )
    parser.add_argument(
        "--motion",
        choices=("safe", "axis-by-axis"),
        default="safe",
        help="safe: up to the safe height, x and y together, down; axis-by-axis: ΔX, ΔY, ΔZ",
    )
    parser.add_argument(
        "--dry-run", action="store_true", help="plan and check every move; move nothing"
    )
    add_planning_arguments(parser)
    parser.add_argument("--seed", type=int, default=0, help="seed of the simulation")
    parser.add_argument("--timeout", type=float, default=None, help="real seconds allowed")
    faults = parser.add_argument_group("faults to inject (simulated platform)")
    faults.add_argument(
        "--end-stop",
        metavar="CHANNEL:UM",
        type=_end_stop,
        default=None,
        help="an end stop on that MCS channel so many µm above its working reading",
    )
    faults.add_argument(
        "--jammed", nargs="*", choices=("N", "S", "W"), default=(), help="grippers that never close"
    )
    faults.add_argument(
        "--silent-after",
        type=int,
        default=None,
        metavar="N",
        help="the controller falls silent after N replies of the run",
    )
    parser.set_defaults(run=_run)


def add_planning_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--config``, ``--planning`` and ``--jaw-tolerance-deg`` (the run's grasp planning)."""
    parser.add_argument(
        "--config",
        type=Path,
        default=None,
        help="TOML file with a [run] table (planning, jaw_tolerance_deg, align_resolution_deg, "
        "regrip_attempts) "
        "and a [grasp] table (Table I, the margin); flags override it (docs/runs.md)",
    )
    parser.add_argument(
        "--planning",
        choices=("rig", "paper"),
        default=None,
        help="rig (default): the paper's conditions, the least-squares turn, only grasps within "
        "the gripper's tolerance, the best aligned first; paper: Eq. (9)'s turn and Table I "
        "alone (docs/runs.md)",
    )
    parser.add_argument(
        "--jaw-tolerance-deg",
        type=float,
        default=None,
        metavar="DEG",
        help="root mean square angle of the grasp sections to their jaws after the turn that "
        "the gripper tolerates (rig planning; default: the simulated gripper's, from its "
        "contact model: 9.0)",
    )
    parser.add_argument(
        "--regrip-attempts",
        type=int,
        default=None,
        metavar="N",
        help="after a slip told from the force curve, open, rise, re-detect, re-plan and grasp "
        "again, at most N times (default 1; 0: the paper's protocol, one closing)",
    )


def run_config(args: argparse.Namespace) -> RunConfig:
    """The ``[run]`` table of ``--config`` with the flags applied (flags override the file).

    Raises `recon.errors.RecordError` subclasses naming the file and key on a bad config.
    """
    from recon.io.config import check_toml_tables, config_from_toml, with_overrides
    from workbench.run import RunConfig

    if args.config is not None:
        check_toml_tables(args.config, ("run", "grasp"))
    return with_overrides(
        config_from_toml(RunConfig, args.config, section="run"),
        {"planning": args.planning, "jaw_tolerance_deg": args.jaw_tolerance_deg,
         "regrip_attempts": args.regrip_attempts},
    )  # fmt: skip


def planning_params(args: argparse.Namespace, sim: SimSettings) -> GraspParams:
    """The grasp planning the config file and the flags ask for (flags override the file).

    Raises `recon.errors.RecordError` subclasses naming the file and key on a bad config.
    """
    from grasp.params import load_grasp_params

    config = run_config(args)
    return config.grasp_params(sim.contact.jaw_tolerance_deg(), load_grasp_params(args.config))


def _end_stop(text: str) -> tuple[int, float]:
    channel, _, offset = text.partition(":")
    try:
        return int(channel), float(offset)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected CHANNEL:UM, got {text!r}") from None


def _run(args: argparse.Namespace) -> int:
    from workbench.simrig.session import SimSettings, run_simulated

    if args.rig is not None:
        print(
            "fiberbond run: error: a run on hardware needs camera adapters and a force channel "
            "(docs/rig.md, Cameras); only the simulated platform is available: omit --rig"
        )
        return 2
    if (args.out / "log.jsonl").exists():
        print(
            f"fiberbond run: error: {args.out / 'log.jsonl'} exists: a run log is never rewritten"
        )
        return 2
    sim = SimSettings(
        seed=args.seed,
        end_stop=args.end_stop,
        jammed=tuple(args.jammed),
        silent_after=args.silent_after,
    )
    grasp = planning_params(args, sim)
    outcome, _ = run_simulated(
        args.dataset,
        args.bond,
        args.out,
        motion=args.motion,
        dry_run=args.dry_run,
        sim=sim,
        grasp=grasp,
        timeout_s=args.timeout,
        regrip_attempts=run_config(args).regrip_attempts,
    )
    if args.dry_run:
        from recon.io.runlog import read_run_log

        log = read_run_log(args.out / "log.jsonl")
        for decision in log.events("decision"):
            if decision["what"] == "dry_run":
                print(f"stage move: {json.dumps(decision['stage_move'])}")
                for m in decision["moves"]:
                    to = ", ".join(f"{v:.1f}" for v in m["to_um"])
                    print(f"  {m['gripper']} {m['axes']:<2} -> ({to}) µm")
                for problem in decision["problems"]:
                    print(f"  refused: {problem}")
    phases = ", ".join(f"{k} {v:.2f} s" for k, v in outcome.phases_s.items())
    print(f"{args.bond}: {outcome.outcome}" + (f" ({outcome.detail})" if outcome.detail else ""))
    if len(outcome.attempts) > 1:
        each = [f"{a['attempt']}: {a['outcome']} (peak {a['peak_mN']:.3f} mN)"
                for a in outcome.attempts]  # fmt: skip
        print("closings: " + ", ".join(each))
    if phases:
        print(f"time per phase (simulated): {phases}")
    if outcome.test_s is not None:
        print(f"time per test: {outcome.test_s:.2f} s")
    if outcome.pull is not None:
        p = outcome.pull
        print(
            f"pull: peak {p['peak_mN']:.3f} mN, energy {p['energy_nJ']:.1f} nJ, "
            f"stiffness {p['stiffness_mN_um']:.3f} mN/µm"
        )
    print(f"log: {args.out / 'log.jsonl'}")
    return 0 if outcome.outcome in ("broken", "planned", "ungraspable") else 1
