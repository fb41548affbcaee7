"""``python -m rig.emulate``: serve an MCS or Navitar emulator, or record a demo session."""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence

from rig.emulate.clock import RealClock, StepClock
from rig.emulate.mcs import McsEmulator, platform_channels
from rig.emulate.navitar import NavitarEmulator
from rig.emulate.serve import EmulatorServer, FaultInjector


def build_parser() -> argparse.ArgumentParser:
    """The emulator command line."""
    parser = argparse.ArgumentParser(
        prog="python -m rig.emulate",
        description="Serve a SmarAct MCS or Navitar controller emulator on a pty or TCP port, "
        "or record a short demo session's traffic log.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    sub = parser.add_subparsers(dest="device", required=True, metavar="DEVICE")
    for name, text in (("mcs", "SmarAct MCS controller"), ("navitar", "Navitar motor controller")):
        p = sub.add_parser(
            name,
            help=f"serve a {text} emulator",
            formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        )
        where = p.add_mutually_exclusive_group(required=True)
        where.add_argument("--pty", action="store_true", help="serve on a new pseudo-terminal")
        where.add_argument("--tcp", metavar="HOST:PORT", default=None, help="serve on TCP")
        p.add_argument(
            "--time-scale", type=float, default=1.0, help="emulated seconds per real second"
        )
        p.add_argument(
            "--step-clock",
            type=float,
            default=None,
            metavar="SECONDS",
            help="virtual clock advancing this much per command instead of real time",
        )
        faults = p.add_argument_group("fault injection (seeded, per reply)")
        faults.add_argument(
            "--drop", type=_probability, default=0.0, metavar="P", help="drop a reply"
        )
        faults.add_argument(
            "--garble",
            type=_probability,
            default=0.0,
            metavar="P",
            help="corrupt a reply (a byte replaced, or cut before its terminator)",
        )
        faults.add_argument(
            "--delay",
            type=float,
            default=0.0,
            metavar="S",
            help="delay replies by S seconds: every reply not dropped or garbled, or with "
            "probability --delay-p",
        )
        faults.add_argument(
            "--delay-p",
            type=_probability,
            default=None,
            metavar="P",
            help="probability of a delayed reply (default: all replies not dropped or garbled)",
        )
        faults.add_argument("--seed", type=int, default=0, help="seed of the fault draws")
    demo = sub.add_parser(
        "demo",
        help="run a short session on the simulated rig, log its traffic",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    demo.add_argument("--log", required=True, help="traffic log file to write")
    return parser


def _probability(text: str) -> float:
    value = float(text)
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a probability in [0, 1], got {text}")
    return value


def _faults(parser: argparse.ArgumentParser, args: argparse.Namespace) -> FaultInjector | None:
    """The fault injector the flags ask for, or None when they ask for none."""
    if args.delay < 0:
        parser.error(f"--delay must be >= 0 seconds, got {args.delay}")
    rest = 1.0 - args.drop - args.garble
    if rest < -1e-12:
        parser.error("--drop and --garble add up to more than 1")
    p_delay = (rest if args.delay_p is None else args.delay_p) if args.delay > 0 else 0.0
    if p_delay > rest + 1e-12:
        parser.error("--drop, --garble and --delay-p add up to more than 1")
    if args.drop == args.garble == p_delay == 0.0:
        return None
    return FaultInjector(
        seed=args.seed,
        p_drop=args.drop,
        p_delay=p_delay,
        p_corrupt=args.garble,
        delay_s=args.delay,
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Run the emulator command line; return the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.device == "demo":
        from rig.demo import record_demo

        path = record_demo(args.log)
        print(f"traffic log written to {path}")
        return 0
    clock = RealClock(args.time_scale) if args.step_clock is None else StepClock(args.step_clock)
    device = (
        McsEmulator(platform_channels(), clock) if args.device == "mcs" else NavitarEmulator(clock)
    )
    faults = _faults(parser, args)
    if args.pty:
        server = EmulatorServer.on_pty(device, faults=faults)
    else:
        host, _, port = args.tcp.rpartition(":")
        server = EmulatorServer.on_tcp(device, host or "127.0.0.1", int(port), faults=faults)
    print(server.url, flush=True)
    try:
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        return 0
    finally:
        server.stop()


if __name__ == "__main__":
    sys.exit(main())
