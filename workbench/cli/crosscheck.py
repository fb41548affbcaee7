"""``fiberbond crosscheck``: a multi-view reconstruction of a sweep against a stereo result."""

from __future__ import annotations

import argparse
from pathlib import Path

from workbench.cli import HelpFormatter


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``crosscheck`` subcommand."""
    parser = subparsers.add_parser(
        "crosscheck",
        help="reconstruct a rotary-stage sweep from all its views and check a stereo result",
        description=(
            "Track both fibres of C1 at angle 0 through every view of SWEEP_JSON along the "
            "epipolar lines, triangulate over all views, bundle-adjust with pycolmap (poses and "
            "intrinsics held), and compare the stereo result with it. Writes OUT/colmap/ "
            "(COLMAP model), OUT/points.ply, OUT/multiview.json (fiberbond-detect/1) and "
            "OUT/crosscheck.json."
        ),
        formatter_class=HelpFormatter,
    )
    parser.add_argument("sweep", metavar="SWEEP_JSON", help="the bond's sweep.json")
    parser.add_argument("--stereo", required=True, help="the bond's stereo result.json")
    parser.add_argument("--out", required=True, help="folder for the outputs")
    parser.add_argument(
        "--threshold-um", type=float, default=15.0, help="grasp-point disagreement that is suspect"
    )
    parser.add_argument(
        "--sift",
        action="store_true",
        help="also run pycolmap's own SIFT extraction, matching and known-pose triangulation "
        "of every view as a second, independent path (tens of seconds per sweep); its report "
        "is crosscheck.json's sift, its model OUT/sift/",
    )
    parser.add_argument(
        "--config",
        default=None,
        help="TOML file with [preprocess], [multiview] and (for --sift) [sift] tables",
    )
    parser.set_defaults(run=_run)


def _run(args: argparse.Namespace) -> int:
    from recon.io.config import config_from_toml
    from recon.io.jsonfile import load_json
    from recon.multiview.reconstruct import MultiviewConfig
    from recon.multiview.sift import SiftConfig
    from recon.params import PreprocessConfig
    from workbench.crosscheck import crosscheck_stage

    preprocess = config_from_toml(PreprocessConfig, args.config, section="preprocess")
    config = config_from_toml(MultiviewConfig, args.config, section="multiview")
    sift = config_from_toml(SiftConfig, args.config, section="sift") if args.sift else None
    path, check = crosscheck_stage(
        Path(args.sweep), Path(args.stereo), Path(args.out), preprocess=preprocess,
        config=config, threshold_um=args.threshold_um, sift=sift,
    )  # fmt: skip
    print(
        f"stereo vs multi-view: mean {check.stereo_vs_multiview_mean_um:.2f} µm, Hausdorff "
        f"{check.stereo_vs_multiview_hausdorff_um:.1f} µm; suspect: {check.suspect}; {path}"
    )
    if sift is not None:
        report = load_json(path)["sift"]
        verdict = f"FAILED on the fibres: {report['why']}" if report["failed"] else "usable"
        print(
            f"SIFT path: {report['points']} points, {report['points_on_fibers']} on the fibres "
            f"covering {report['coverage']:.0%} of them; {verdict}"
        )
    return 0
