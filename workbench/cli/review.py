"""``fiberbond review``: renders and a review sheet of detection results, or the review app."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from workbench.cli import HelpFormatter


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``review`` subcommand."""
    parser = subparsers.add_parser(
        "review",
        help="render every bond's plan and write a review sheet, or serve the review app",
        description=(
            "Off-screen renders of each bond of a results folder (detect --dataset's, a study's "
            "or a pipeline run's): 2D overlays on both camera images, top/side/oblique views "
            "and a turntable of the 3D scene, a self-contained interactive 3D page, and "
            "OUT/index.html, a sortable sheet linking them. With --serve, a local web app to "
            "step through the bonds and accept, reject or flag each (saved to OUT/reviews.csv)."
        ),
        formatter_class=HelpFormatter,
    )
    parser.add_argument("source", metavar="RESULTS_OR_STUDY_DIR", help="folder of results")
    parser.add_argument("--out", required=True, help="folder for the renders and index.html")
    parser.add_argument(
        "--dataset", default=None, help="the results' dataset (default: their summary.json's)"
    )
    parser.add_argument(
        "--calib",
        default=None,
        help="their calibration (default: their summary's, or the dataset's)",
    )
    parser.add_argument(
        "--multiview", default=None, help="cross-check folder holding <id>/multiview.json"
    )
    parser.add_argument(
        "--workers", type=int, default=None, help="processes (default: the machine's cores)"
    )
    parser.add_argument("--width-px", type=int, default=1024, help="width of the 3D views")
    parser.add_argument("--gif-frames", type=int, default=24, help="turntable frames (0: none)")
    parser.add_argument(
        "--overlay-px", type=int, default=1200, help="longer side of the 2D overlays"
    )
    parser.add_argument(
        "--no-interactive", action="store_true", help="skip the interactive vtk.js pages"
    )
    parser.add_argument("--overwrite", action="store_true", help="render unchanged bonds again")
    parser.add_argument("--serve", action="store_true", help="serve the interactive review app")
    parser.add_argument("--port", type=int, default=8080, help="--serve: port")
    parser.add_argument("--host", default="127.0.0.1", help="--serve: address to bind")
    parser.add_argument("--reviewer", default=None, help="--serve: your name for reviews.csv")
    parser.set_defaults(run=_run)


def _run(args: argparse.Namespace) -> int:
    from workbench.review.run import ReviewConfig, default_workers, review_results

    if args.width_px < 64 or args.overlay_px < 64 or args.gif_frames < 0:
        print(
            "fiberbond review: error: expected --width-px and --overlay-px >= 64 and "
            "--gif-frames >= 0",
            file=sys.stderr,
        )
        return 2
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        print(f"fiberbond review: error: --out {out} is a file, not a folder", file=sys.stderr)
        return 2
    config = ReviewConfig(
        width_px=args.width_px,
        gif_frames=args.gif_frames,
        overlay_px=args.overlay_px,
        interactive=not args.no_interactive,
    )
    index = review_results(
        Path(args.source),
        out,
        config=config,
        workers=args.workers or default_workers(),
        overwrite=args.overwrite,
        dataset=None if args.dataset is None else Path(args.dataset),
        calib=None if args.calib is None else Path(args.calib),
        multiview_dir=None if args.multiview is None else Path(args.multiview),
    )
    print(f"review sheet: {index}")
    if not args.serve:
        return 0
    from workbench.review.app import serve
    from workbench.review.run import locate_inputs

    inputs = locate_inputs(
        Path(args.source),
        dataset=None if args.dataset is None else Path(args.dataset),
        calib=None if args.calib is None else Path(args.calib),
    )
    return serve(out, inputs, host=args.host, port=args.port, reviewer=args.reviewer)
