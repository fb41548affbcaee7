"""Calibration on generated sequences with the jaws in view, against the true calibration.

Renders full-resolution calibration sequences once into ``--cache`` (204 images each, reused
on later runs), calibrates each and prints, per sequence: the images rejected per gripper and
camera (of 32), every camera matrix's held-out RMS distance from the true one (points of the
working volume projected with both, recon.calibration.compare), t_c and the stage axis.

Kinds of sequence (seeds are fresh: not the sample's, not the tests'):
- ``plain``: grids only, the generator's default imaging (the accuracy reference);
- ``jaws``: a jaw around each grid and another gripper in view, default imaging;
- ``harsh``: jaws, another one or two grippers, the holder edge, dust, and imaging drawn per
  sequence from 1.5-2.5 px blur, 3-6 DN read noise, 10-30 DN gradient, 0.1-0.35 vignetting
  and 0-10 DN stray light; a harsh sequence of an even seed carries flat-field frames.

Run it under the shared lock, e.g. ``flock /tmp/bench.lock .venv/bin/python
scripts/bench_calibration.py``; ``--kinds plain --calibrate-only`` with ``PYTHONPATH`` set to
another checkout calibrates the cached sequences with that checkout's detector.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from recon.calibration import calibrate_sequence
from recon.calibration.compare import compare_calibrations
from recon.io.calib import CAMERAS, read_calib

#: 7101-7304 tuned the detector (issue 16: 7301 and 7302 first, 7303 and 7304 after their
#: fresh report); 7211, 7212 and 7311-7313 were first rendered to report the detector that
#: followed them, never used to choose anything (they then tuned session 6's choice of
#: surround); 7321 and 7322 were first rendered to report that choice.
SEEDS = {
    "plain": (7101,),
    "jaws": (7201, 7202, 7211, 7212),
    "harsh": (7301, 7302, 7303, 7304, 7311, 7312, 7313, 7321, 7322),
}


def render(kind: str, seed: int, out: Path, workers: int) -> Path:
    """Render one sequence into ``out`` unless it is there already; return sequence.json."""
    path = out / "sequence.json"
    if path.is_file():
        return path
    from workbench.synth.calibration_scene import ImageStyle, synth_calibration
    from workbench.synth.clutter import SceneClutter

    rng = np.random.default_rng(seed + 1_000_000)
    style, clutter, flat = None, SceneClutter(), False
    if kind == "jaws":
        clutter = SceneClutter(jaws=True, other_grippers=1)
    elif kind == "harsh":
        style = ImageStyle(
            blur_px=float(rng.uniform(1.5, 2.5)),
            read_noise_dn=float(rng.uniform(3, 6)),
            gradient_dn=float(rng.uniform(10, 30)),
            vignetting=float(rng.uniform(0.1, 0.35)),
            background_dn=float(rng.uniform(0, 10)),
        )
        clutter = SceneClutter(
            jaws=True,
            other_grippers=int(rng.integers(1, 3)),
            holder_edge=True,
            dust=int(rng.integers(10, 31)),
        )
        flat = seed % 2 == 0
    return synth_calibration(
        out, seed=seed, workers=workers, style=style, clutter=clutter, flat_field=flat
    )


def measure(sequence: Path, workers: int) -> list[str]:
    """Calibrate one sequence and return its table rows."""
    start = time.perf_counter()
    report = calibrate_sequence(sequence, workers=workers)
    seconds = time.perf_counter() - start
    truth = read_calib(sequence.parent / "calib_true.json")
    comparison = compare_calibrations(report.calibration, truth, seed=0)
    rejected = {}
    for r in report.rejections:
        frame = r.image.parent.name
        cam = "C1" if r.image.name.startswith("c1") else "C2"
        rejected[frame, cam] = rejected.get((frame, cam), 0) + 1
    rows = []
    for f in comparison.frames:
        for cam in CAMERAS:
            n = next(m.n_points for m in report.matrices if (m.camera, m.frame) == (cam, f.frame))
            rows.append(
                f"| {sequence.parent.name} | {f.frame} {cam} | {rejected.get((f.frame, cam), 0)} "
                f"| {n} | {f.reprojection_rms_px[cam]:.4f} |"
            )
    target = rejected.get(("target", "C1"), 0) + rejected.get(("target", "C2"), 0)
    point = comparison.axis_point_error_um
    angle = comparison.axis_angle_error_deg
    rows.append(
        f"| {sequence.parent.name} | target | {target} | - | t_c {comparison.t_c_error_px:.3f} px, "
        f"axis {'-' if point is None else f'{point:.3f}'} µm / "
        f"{'-' if angle is None else f'{angle:.4f}'}°, {seconds:.0f} s |"
    )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--cache", type=Path, default=Path("/tmp/fiberbond_calib_bench"))
    parser.add_argument("--kinds", nargs="+", default=list(SEEDS), choices=list(SEEDS))
    parser.add_argument(
        "--only", nargs="+", default=None, help="sequence names to run, e.g. jaws_7201"
    )
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--render-only", action="store_true")
    parser.add_argument("--calibrate-only", action="store_true")
    args = parser.parse_args()
    sequences = []
    for kind in args.kinds:
        for seed in SEEDS[kind]:
            out = args.cache / f"{kind}_{seed}"
            if args.only is not None and out.name not in args.only:
                continue
            if args.calibrate_only:
                sequences.append(out / "sequence.json")
            else:
                sequences.append(render(kind, seed, out, args.workers))
    if args.render_only:
        return
    print(f"load average before: {os.getloadavg()[0]:.2f}")
    print("| sequence | matrix | rejected of 32 | points | held-out RMS vs truth, px |")
    print("|---|---|---|---|---|")
    for sequence in sequences:
        for row in measure(sequence, args.workers):
            print(row, flush=True)
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
