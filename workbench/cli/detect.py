"""``fiberbond detect``: find a bond in a stereo pair and reconstruct its fibres in 3D."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from recon.io.calib import FRAMES, read_calib
from recon.io.config import check_toml_tables, config_from_toml, with_overrides
from recon.parallel import default_workers, start_server
from workbench import preload
from workbench.cli import HelpFormatter, add_executor_args


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``detect`` subcommand."""
    parser = subparsers.add_parser(
        "detect",
        help="detect a bond in an image pair and reconstruct its two fibres",
        description=(
            "Write a fiberbond-detect/1 result: legal, reason, the fibres A and B and the bond "
            "point in --frame, and for a legal bond its grasp plan (points, stage turn alpha, "
            "gripper targets). Either C1_IMAGE C2_IMAGE --calib CALIB --out RESULT.json, or "
            "--dataset DIR --out FOLDER (every bond into FOLDER/<id>.json)."
        ),
        formatter_class=HelpFormatter,
    )
    parser.add_argument("images", nargs="*", metavar="IMAGE", help="C1 and C2 image files")
    parser.add_argument("--calib", default=None, help="calib.json (pair mode)")
    parser.add_argument(
        "--dataset", default=None, help="dataset folder or its dataset.json (dataset mode)"
    )
    parser.add_argument("--out", required=True, help="result.json (pair) or folder (dataset)")
    parser.add_argument("--lineset", default=None, help="also write the fibres as a PLY line set")
    parser.add_argument(
        "--frame", choices=FRAMES, default=None, help="reconstruction frame (default: N)"
    )
    parser.add_argument(
        "--config", default=None, help="TOML file with [preprocess], [detect] and [grasp] tables"
    )
    parser.add_argument(
        "--no-grasp", action="store_true", help="reconstruct only; skip the grasp step"
    )
    parser.add_argument(
        "--matcher",
        choices=("epipolar", "curvature"),
        default=None,
        help="correspondence matcher (default: epipolar; curvature is the paper's)",
    )
    parser.add_argument(
        "--T",
        type=_threshold,
        default=None,
        help='low threshold T in DN above the background, or "auto": k_sigma noise levels '
        '(default: auto; the paper: 30 with [preprocess] background = "none")',
    )
    parser.add_argument(
        "--background",
        choices=("grid", "none"),
        default=None,
        help="background taken off before thresholding: estimated from the image (grid) or "
        "none, the paper (default: grid)",
    )
    parser.add_argument(
        "--D-px", type=int, default=None, help="max trash diameter D in px (default: 100)"
    )
    parser.add_argument(
        "--W-um", type=float, default=None, help="max fibre width W in µm (default: 50)"
    )
    add_executor_args(parser)
    parser.add_argument(
        "--no-prefetch",
        action="store_true",
        help="--dataset: decode each bond's images just before computing it, on the worker's "
        "one thread, so each worker keeps one core busy (default: decode the next bond on a "
        "second thread meanwhile, about 1.4 cores per worker and a faster run)",
    )
    parser.set_defaults(run=_run)


def _run(args: argparse.Namespace) -> int:
    if (
        args.dataset is not None
        and args.scheduler is None
        and (args.workers or default_workers()) > 1
    ):
        # The pool's workers fork from a server that imports detection's modules: started now,
        # its imports run beside this process's own (and are wasted only when every bond
        # turns out to be current already).
        start_server(preload.DETECT)
    # Imported here so that --help loads no configs; the vision stack only in pair mode (a
    # dataset's bonds import it where they compute: a pool's parent never does).
    from grasp.params import load_grasp_params
    from recon.params import PreprocessConfig, detect_config_from_mapping, load_detect_config

    if args.config is not None:
        check_toml_tables(args.config, ("preprocess", "detect", "grasp"))
    preprocess = with_overrides(
        config_from_toml(PreprocessConfig, args.config, section="preprocess"),
        {"T": args.T, "background": args.background, "D_px": args.D_px, "W_um": args.W_um},
    )
    flags = {"frame": args.frame, "matcher": args.matcher}
    config = detect_config_from_mapping(
        {k: v for k, v in flags.items() if v is not None},
        source=None,
        base=load_detect_config(args.config),
    )
    grasp = None if args.no_grasp else load_grasp_params(args.config)
    if args.dataset is not None:
        if args.images or args.calib or args.lineset:
            return _usage("--dataset takes no images, --calib or --lineset")
        from workbench.detect_stage import detect_dataset

        dataset = Path(args.dataset)
        if dataset.is_dir():
            dataset = dataset / "dataset.json"
        s = detect_dataset(
            dataset, args.out, config=config, preprocess=preprocess, grasp=grasp,
            workers=args.workers, scheduler=args.scheduler, overwrite=args.overwrite,
            prefetch=not args.no_prefetch,
        )  # fmt: skip
        total = s.legal + s.illegal + len(s.errors)
        reasons = ", ".join(f"{k} {v}" for k, v in sorted(s.reasons.items())) or "none"
        for bond_id, message in s.errors.items():
            print(f"fiberbond detect: error: bond {bond_id}: {message}", file=sys.stderr)
        print(
            f"{total} bonds in {s.seconds:.1f} s: {s.legal} legal ({s.graspable} graspable), "
            f"{s.illegal} illegal "
            f"(reasons: {reasons}), {len(s.errors)} errors, {s.resumed} kept from an earlier "
            f"run; results in {args.out}, summary {s.path or 'not written'}"
        )
        if s.summary_error is not None:
            print(f"fiberbond detect: error: {s.summary_error}", file=sys.stderr)
        return 1 if s.errors or s.summary_error else 0
    if args.workers is not None or args.scheduler is not None or args.overwrite or args.no_prefetch:
        return _usage("--workers, --scheduler, --overwrite and --no-prefetch are for --dataset")
    if len(args.images) != 2 or args.calib is None:
        return _usage("expected two images (C1 then C2) and --calib, or --dataset")
    from recon.io.result import write_result
    from workbench.detection import detect_files

    calib = read_calib(args.calib)
    result = detect_files(
        args.images[0],
        args.images[1],
        calib,
        config=config,
        preprocess=preprocess,
        lineset_path=args.lineset,
        grasp=grasp,
    )
    path = write_result(args.out, result)
    state = "legal" if result.legal else f"illegal ({result.reason})"
    if result.legal and grasp is not None:
        state += ", graspable" if result.graspable else f", ungraspable ({result.reason})"
    print(f"wrote {path}: {state}")
    if args.lineset:
        print(f"wrote {args.lineset}" if result.legal else "no line set: the bond is illegal")
    return 0


def _threshold(text: str) -> int | str:
    if text == "auto":
        return text
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected "auto" or a grey level, got {text!r}') from None


def _usage(message: str) -> int:
    print(f"fiberbond detect: usage error: {message}", file=sys.stderr)
    return 2
