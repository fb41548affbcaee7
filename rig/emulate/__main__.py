"""``python -m rig.emulate``: serve an MCS or Navitar emulator, or record a demo session."""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence

from rig.emulate.clock import RealClock, StepClock
from rig.emulate.mcs import McsEmulator, platform_channels
from rig.emulate.navitar import NavitarEmulator
from rig.emulate.serve import EmulatorServer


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
    demo = sub.add_parser(
        "demo",
        help="run a short session on the simulated rig, log its traffic",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    demo.add_argument("--log", required=True, help="traffic log file to write")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the emulator command line; return the exit code."""
    args = build_parser().parse_args(argv)
    if args.device == "demo":
        from rig.demo import record_demo

        path = record_demo(args.log)
        print(f"traffic log written to {path}")
        return 0
    clock = RealClock(args.time_scale) if args.step_clock is None else StepClock(args.step_clock)
    device = (
        McsEmulator(platform_channels(), clock) if args.device == "mcs" else NavitarEmulator(clock)
    )
    if args.pty:
        server = EmulatorServer.on_pty(device)
    else:
        host, _, port = args.tcp.rpartition(":")
        server = EmulatorServer.on_tcp(device, host or "127.0.0.1", int(port))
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
