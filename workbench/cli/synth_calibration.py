"""``synth-calibration OUT``: render a synthetic calibration sequence."""

from __future__ import annotations

import argparse
from pathlib import Path

from workbench.cli import HelpFormatter
from workbench.synth.calibration_scene import ImageStyle, synth_calibration
from workbench.synth.clutter import SceneClutter


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``synth-calibration`` subcommand."""
    parser = subparsers.add_parser(
        "synth-calibration",
        help="render dot-grid and test-target images with sensor readings (sequence.json)",
        description="Render each gripper's dot grid at 32 positions in both cameras, and the "
        "test target at several stage turns, with the cameras of --like or of a new random rig; "
        "write sequence.json and the true calibration calib_true.json.",
        formatter_class=HelpFormatter,
    )
    parser.add_argument("out", type=Path, metavar="OUT", help="folder to write the sequence to")
    parser.add_argument(
        "--like",
        type=Path,
        default=None,
        help="calib.json whose cameras to use (default: a new random rig)",
    )
    parser.add_argument("--seed", type=int, default=0, help="random seed")
    parser.add_argument(
        "--scale", type=_positive, default=1.0, help="image size factor (same field of view)"
    )
    parser.add_argument(
        "--workers", type=_count, default=2, help="processes rendering images in parallel"
    )
    scene = parser.add_argument_group("what else the images show (a real rig's clutter)")
    scene.add_argument("--jaws", action="store_true", help="a jaw around each gripper grid")
    scene.add_argument(
        "--other-grippers", type=_whole, default=0, help="other grippers' jaws per image"
    )
    scene.add_argument("--holder-edge", action="store_true", help="the sample holder's edge")
    scene.add_argument("--dust", type=_whole, default=0, help="dust specks per image")
    light = parser.add_argument_group("imaging")
    light.add_argument(
        "--blur-px", type=_positive, default=None, help="optics blur sigma (default 1 px x scale)"
    )
    light.add_argument("--noise-dn", type=_non_negative, default=0.3, help="read noise sigma, DN")
    light.add_argument("--stray-dn", type=_non_negative, default=0.0, help="stray light, DN")
    light.add_argument(
        "--gradient-dn", type=_non_negative, default=0.0, help="stray-light gradient, DN"
    )
    light.add_argument(
        "--vignetting", type=_fraction, default=0.0, help="illumination fall-off at the corners"
    )
    light.add_argument("--flat-field", action="store_true", help="write dark and flat frames (ff/)")
    parser.set_defaults(run=_run)


def _run(args: argparse.Namespace) -> int:
    style = ImageStyle(
        blur_px=args.blur_px if args.blur_px is not None else max(0.5, 1.0 * args.scale),
        read_noise_dn=args.noise_dn,
        background_dn=args.stray_dn,
        gradient_dn=args.gradient_dn,
        vignetting=args.vignetting,
    )
    clutter = SceneClutter(
        jaws=args.jaws,
        other_grippers=args.other_grippers,
        holder_edge=args.holder_edge,
        dust=args.dust,
    )
    path = synth_calibration(
        args.out,
        like=args.like,
        seed=args.seed,
        scale=args.scale,
        workers=args.workers,
        style=style,
        clutter=clutter,
        flat_field=args.flat_field,
    )
    print(f"wrote {path} and {path.parent / 'calib_true.json'}")
    return 0


def _positive(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text}")
    return value


def _count(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text}")
    return value


def _whole(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 0, got {text}")
    return value


def _non_negative(text: str) -> float:
    value = float(text)
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text}")
    return value


def _fraction(text: str) -> float:
    value = float(text)
    if not 0 <= value < 1:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1), got {text}")
    return value
