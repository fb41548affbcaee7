"""Synthetic calibration sequences: dot-grid images of each gripper and of a test target.

Each gripper's grid lies in a plane fixed in its manipulator's frame, slightly tilted, with its
origin at the sensor reading; it is imaged at 32 positions spread through the working volume
in x, y and z, every grid fully inside both views. The test target is a grid on the sample
plane (through the stage axis point, perpendicular to the axis), imaged at several stage
turns about the axis (counter-clockwise seen from above). Dots are rendered with an exact
area-coverage edge (anti-aliased), blurred by the optics and given shot and read noise.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from recon.calibration.grid import GRIPPER_LAYOUTS, TARGET_LAYOUT, GridLayout
from recon.camera import project, triangulate
from recon.errors import InputError
from recon.io.calib import CAMERAS, Calibration, read_calib, write_calib
from recon.io.images import write_png
from recon.io.sequence import (
    CalibrationSequence,
    GridPosition,
    ManipulatorSequence,
    StageTurn,
    TargetSequence,
    write_sequence,
)
from recon.parallel import process_pool
from workbench.synth.rig import random_rig

N_POSITIONS = 32
TURN_ANGLES_DEG = (0.0, 60.0, 120.0, 180.0, 240.0, 300.0)
SENSOR_NOISE_UM = 0.07
PNG_COMPRESSION = 2


@dataclass(frozen=True)
class DotPattern:
    """A planar dot grid placed in a frame: dot (i, j) at ``origin + pitch * (i ax + j ay)``."""

    layout: GridLayout
    origin_um: np.ndarray  # (3,) µm, the origin dot's centre
    axes: np.ndarray  # (2, 3) orthonormal grid x and y axes in the frame

    @property
    def dots_um(self) -> np.ndarray:
        """Centres of the dots present, in ``layout.index`` order, (K, 3) µm."""
        return self.origin_um + self.layout.pitch_um * (self.layout.index @ self.axes)


@dataclass(frozen=True)
class ImageStyle:
    """How the camera renders dots."""

    blur_px: float = 1.0
    """Standard deviation of the optics' Gaussian blur, px."""
    peak_dn: float = 200.0
    """Grey level of a dot's flat top, DN."""
    read_noise_dn: float = 0.3
    """Read noise standard deviation, DN; the background sits at 0 DN (crossed polarisers)."""
    gain_dn: float = 0.5
    """Shot-noise variance per DN of signal."""


@dataclass(frozen=True)
class CalibrationPlan:
    """The true geometry of a synthetic calibration sequence."""

    calibration: Calibration  # the true matrices the images are rendered with
    grids: dict[str, tuple[DotPattern, ...]]  # frame -> the grid at each position (truth)
    readings_um: dict[str, np.ndarray]  # frame -> (N, 3) recorded readings, with sensor noise
    stage_frame: str  # the frame of the stage axis and of the target
    target: tuple[DotPattern, ...]  # the test target at each stage turn, in stage_frame
    angles_rad: np.ndarray  # (A,) stage turns, counter-clockwise seen from above


def render_image(
    size: tuple[int, int],
    P: np.ndarray,
    patterns: list[DotPattern],
    rng: np.random.Generator,
    *,
    style: ImageStyle | None = None,
) -> np.ndarray:
    """Render dot patterns as camera P sees them (bright on dark), (H, W) uint8.

    Only each pattern's neighbourhood is rasterised: every pixel there is mapped back onto the
    pattern's plane (the plane-to-image homography is exact), and a dot covers it by the
    pixel-wide linear ramp of its distance to the dot's edge.
    """
    style = style or ImageStyle()
    width, height = size
    signal = np.zeros((height, width), dtype=np.float32)
    boxes = [_add_pattern(signal, P, pattern, style) for pattern in patterns]
    # Away from the dots a pixel is quantised read noise clipped at 0: draw its level from
    # one uniform number by the levels' exact probabilities, four times faster than normals.
    uniform = rng.random((height, width), dtype=np.float32)
    image = np.zeros((height, width), dtype=np.uint8)
    if style.read_noise_dn > 0:
        for level in range(1, 8):
            p = 0.5 * math.erfc((level - 0.5) / (style.read_noise_dn * math.sqrt(2)))
            if p < 1e-9:
                break
            image += uniform < p
    boxes = [b for b in boxes if b is not None]
    if boxes:
        y0, x0 = min(b[0] for b in boxes), min(b[2] for b in boxes)
        y1, x1 = max(b[1] for b in boxes), max(b[3] for b in boxes)
        local = signal[y0:y1, x0:x1]
        sigma = np.sqrt(style.read_noise_dn**2 + style.gain_dn * local)
        noise = rng.standard_normal(local.shape, dtype=np.float32)
        image[y0:y1, x0:x1] = np.clip(np.rint(local + sigma * noise), 0, 255).astype(np.uint8)
    return image


def plan_calibration(
    calibration: Calibration,
    rng: np.random.Generator,
    *,
    n_positions: int = N_POSITIONS,
    style: ImageStyle | None = None,
) -> CalibrationPlan:
    """Draw grid positions and target turns for a calibration with a stage axis.

    Positions are a Latin hypercube over a box above the sample plane (x, y across the central
    60 % of the field, z 100-1500 µm above the plane), moved into each manipulator's frame
    through the true camera matrices, and pulled in toward the centre until the grid is inside
    both views.
    """
    style = style or ImageStyle()
    stage = calibration.stage
    if stage is None:
        raise InputError(calibration.source, "missing: the sample plane needs it", key="stage")
    a, d = stage.point_um, stage.direction
    e1 = _unit(np.array([1.0, 0.0, 0.0]) - d[0] * d)
    e2 = np.cross(d, e1)
    pix_um = calibration.pixel_size_um("C1")
    width, height = calibration.image_size
    half = 0.3 * np.array([width, height]) * pix_um
    grids, readings = {}, {}
    for frame in calibration.frames:
        layout = GRIPPER_LAYOUTS[frame]

        def to_frame(X: np.ndarray, frame: str = frame) -> np.ndarray:
            return transfer_points(calibration, stage.frame, frame, X)

        up = _unit(to_frame(a + 1000.0 * d) - to_frame(a))
        gx = _unit(np.array([1.0, 0.0, 0.0]) - up[0] * up)
        gy = np.cross(up, gx)
        yaw = np.deg2rad(rng.uniform(-10, 10))
        gx, gy = np.cos(yaw) * gx + np.sin(yaw) * gy, -np.sin(yaw) * gx + np.cos(yaw) * gy
        tilt_dir = rng.uniform(0, 2 * np.pi)
        tilt_axis = np.cos(tilt_dir) * gx + np.sin(tilt_dir) * gy
        R = _rotation(tilt_axis, np.deg2rad(rng.uniform(2, 5)))
        axes = np.stack([R @ gx, R @ gy])
        centre_offset = layout.pitch_um * np.array([layout.n_x - 1, layout.n_y - 1]) / 2 @ axes
        cube = _latin_hypercube(rng, n_positions)
        patterns = []
        for x, y, z in cube:
            for _ in range(20):
                centre = a + x * half[0] * e1 + y * half[1] * e2 + (100 + 1400 * z) * d
                origin = to_frame(centre)[0] - centre_offset
                pattern = DotPattern(layout, origin, axes)
                if _in_view(calibration, frame, pattern, style):
                    break
                x, y = 0.85 * x, 0.85 * y
            else:
                raise InputError(calibration.source, f"the {frame} grid does not fit in view")
            patterns.append(pattern)
        grids[frame] = tuple(patterns)
        truth = np.array([p.origin_um for p in patterns])
        readings[frame] = truth + rng.normal(0.0, SENSOR_NOISE_UM, truth.shape)
    angles = np.deg2rad(np.array(TURN_ANGLES_DEG))
    yaw = rng.uniform(0, 2 * np.pi)
    tx = np.cos(yaw) * e1 + np.sin(yaw) * e2
    axes = np.stack([tx, np.cross(d, tx)])
    centre = a + rng.normal(0.0, 40.0, 2) @ np.stack([e1, e2])
    extent = TARGET_LAYOUT.pitch_um * np.array([TARGET_LAYOUT.n_x - 1, TARGET_LAYOUT.n_y - 1])
    origin = centre - (extent / 2) @ axes
    target = []
    for angle in angles:
        R = _rotation(d, angle)
        pattern = DotPattern(TARGET_LAYOUT, a + R @ (origin - a), axes @ R.T)
        if not _in_view(calibration, stage.frame, pattern, style):
            raise InputError(calibration.source, "the test target does not fit in both views")
        target.append(pattern)
    return CalibrationPlan(calibration, grids, readings, stage.frame, tuple(target), angles)


def synth_calibration(
    out_dir: str | Path,
    *,
    like: str | Path | None = None,
    seed: int = 0,
    scale: float = 1.0,
    workers: int = 1,
    extra: Mapping[str, Any] | None = None,
) -> Path:
    """Render a calibration sequence into ``out_dir``; return the path of its sequence.json.

    ``extra`` keys are added to sequence.json (the pipeline's provenance block).

    The cameras are those of the calibration ``like`` (resized by ``scale``) or of a new random
    rig. The true calibration is written beside as ``calib_true.json``; its tool offsets and
    zoom go into sequence.json to be copied into the solved calibration, since grid images
    cannot show them.
    """
    out = Path(out_dir)
    rng = np.random.default_rng(seed)
    if like is not None:
        truth = _scaled(read_calib(like), scale)
    else:
        truth = random_rig(rng, scale=scale).calibration()
    style = ImageStyle(blur_px=max(0.5, 1.0 * scale))
    plan = plan_calibration(truth, rng, style=style)
    jobs: list[tuple[Path, np.ndarray, DotPattern]] = []  # image, camera matrix, pattern
    manipulators = {}
    for frame, patterns in plan.grids.items():
        positions = []
        for i, pattern in enumerate(patterns):
            images = {c: out / frame / f"{c.lower()}_{i:02d}.png" for c in CAMERAS}
            jobs.extend((path, truth.P[cam][frame], pattern) for cam, path in images.items())
            positions.append(GridPosition(plan.readings_um[frame][i], images))
        manipulators[frame] = ManipulatorSequence(frame, GRIPPER_LAYOUTS[frame], tuple(positions))
    turns = []
    for k, (angle, pattern) in enumerate(zip(plan.angles_rad, plan.target, strict=True)):
        images = {c: out / "target" / f"{c.lower()}_{k:02d}.png" for c in CAMERAS}
        jobs.extend((path, truth.P[cam][plan.stage_frame], pattern) for cam, path in images.items())
        turns.append(StageTurn(float(angle), images))
    for folder in {path.parent for path, _, _ in jobs}:
        folder.mkdir(parents=True, exist_ok=True)
    # One child seed per image, so an image's noise does not depend on the worker drawing it.
    seeds = np.random.SeedSequence(seed).spawn(len(jobs))
    tasks = [
        (path, truth.image_size, P, [pattern], child, style)
        for (path, P, pattern), child in zip(jobs, seeds, strict=True)
    ]
    if workers > 1:
        with process_pool(workers) as pool:
            list(pool.map(_render_file, tasks, chunksize=4))
    else:
        for task in tasks:
            _render_file(task)
    sequence = CalibrationSequence(
        image_size=truth.image_size,
        manipulators=manipulators,
        target=TargetSequence(TARGET_LAYOUT, plan.stage_frame, turns[0].images, tuple(turns)),
        tool_offsets_um=dict(truth.tool_offsets_um),
        zoom=truth.zoom,
        extra={
            "synth": {
                "like": None if like is None else str(like),
                "seed": seed,
                "scale": scale,
                "style": asdict(style),
                "sensor_noise_um": SENSOR_NOISE_UM,
            },
            **(extra or {}),
        },
    )
    write_calib(out / "calib_true.json", replace(truth, reprojection_rms_px={}))
    return write_sequence(out / "sequence.json", sequence)


def _render_file(task: tuple) -> None:
    path, size, P, patterns, seed, style = task
    image = render_image(size, P, patterns, np.random.default_rng(seed), style=style)
    write_png(path, image, compression=PNG_COMPRESSION, rle=True)


def _add_pattern(
    signal: np.ndarray, P: np.ndarray, pattern: DotPattern, style: ImageStyle
) -> tuple[int, int, int, int] | None:
    """Add the pattern's dots to ``signal``; return the rows and columns touched, or None."""
    layout = pattern.layout
    H = np.c_[P[:, :3] @ pattern.axes.T, P[:, :3] @ pattern.origin_um + P[:, 3]]
    nodes = layout.index * layout.pitch_um
    dots_px = _apply_h(H, nodes)
    cell = _apply_h(H, np.array([[0.0, 0.0], [layout.pitch_um, 0.0], [0.0, layout.pitch_um]]))
    px_per_pitch = np.sqrt(abs(np.linalg.det(np.stack([cell[1] - cell[0], cell[2] - cell[0]]))))
    pix_um = layout.pitch_um / px_per_pitch
    margin = layout.origin_diameter_um / 2 / pix_um + 4 * style.blur_px + 3
    height, width = signal.shape
    x0, y0 = np.maximum(np.floor(dots_px.min(axis=0) - margin).astype(int), 0)
    x1 = min(int(np.ceil(dots_px[:, 0].max() + margin)) + 1, width)
    y1 = min(int(np.ceil(dots_px[:, 1].max() + margin)) + 1, height)
    if x1 <= x0 or y1 <= y0:
        return None
    vv, uu = np.mgrid[y0:y1, x0:x1].astype(np.float64)
    st = np.stack([uu, vv, np.ones_like(uu)], axis=-1) @ np.linalg.inv(H).T
    s, t = st[..., 0] / st[..., 2], st[..., 1] / st[..., 2]
    i = np.rint(s / layout.pitch_um).astype(np.int64)
    j = np.rint(t / layout.pitch_um).astype(np.int64)
    radius = np.zeros((layout.n_y + 2, layout.n_x + 2))
    radius[layout.index[:, 1] + 1, layout.index[:, 0] + 1] = layout.diameters_um / 2
    inside = (i >= -1) & (i <= layout.n_x) & (j >= -1) & (j <= layout.n_y)
    r = np.where(
        inside, radius[np.clip(j + 1, 0, layout.n_y + 1), np.clip(i + 1, 0, layout.n_x + 1)], 0
    )
    dist = np.hypot(s - i * layout.pitch_um, t - j * layout.pitch_um)
    cover = np.where(r > 0, np.clip((r - dist) / pix_um + 0.5, 0.0, 1.0), 0.0)
    patch = cv2.GaussianBlur((style.peak_dn * cover).astype(np.float32), (0, 0), style.blur_px)
    signal[y0:y1, x0:x1] += patch
    return int(y0), int(y1), int(x0), int(x1)


def _in_view(calib: Calibration, frame: str, pattern: DotPattern, style: ImageStyle) -> bool:
    width, height = calib.image_size
    for cam in CAMERAS:
        m = project(calib.P[cam][frame], pattern.dots_um)
        pix_um = calib.pixel_size_um(cam)
        margin = pattern.layout.origin_diameter_um / 2 / pix_um + 4 * style.blur_px + 3
        if np.any(m < margin) or np.any(m > np.array([width, height]) - 1 - margin):
            return False
    return True


def transfer_points(calib: Calibration, src: str, dst: str, points_um: np.ndarray) -> np.ndarray:
    """Map points of frame ``src`` into frame ``dst`` through both cameras' matrices."""
    X = np.asarray(points_um, dtype=np.float64).reshape(-1, 3)
    if src == dst:
        return X
    m1, m2 = (project(calib.P[c][src], X) for c in CAMERAS)
    return triangulate(calib.P["C1"][dst], calib.P["C2"][dst], m1, m2)


def _scaled(calib: Calibration, scale: float) -> Calibration:
    """The calibration of the same cameras with images resized by ``scale``."""
    if scale == 1.0:
        return calib
    # Pixel centres sit at integer coordinates, so resizing maps u to scale*(u+0.5)-0.5.
    S = np.array([[scale, 0, 0.5 * scale - 0.5], [0, scale, 0.5 * scale - 0.5], [0, 0, 1]])
    width, height = calib.image_size
    return replace(
        calib,
        image_size=(round(width * scale), round(height * scale)),
        P={c: {f: S @ P for f, P in per.items()} for c, per in calib.P.items()},
        t_c_px=calib.t_c_px * scale,
        reprojection_rms_px={},
    )


def _latin_hypercube(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 3) points: x, y in [-1, 1] and z in [0, 1], one per stratum along each axis."""
    u = np.stack([(rng.permutation(n) + rng.uniform(size=n)) / n for _ in range(3)], axis=1)
    return np.c_[2 * u[:, :2] - 1, u[:, 2]]


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Right-handed rotation by ``angle`` about the unit ``axis`` (Rodrigues)."""
    k = _unit(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def _unit(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64).ravel()
    return v / np.linalg.norm(v)


def _apply_h(H: np.ndarray, xy: np.ndarray) -> np.ndarray:
    m = np.c_[xy, np.ones(len(xy))] @ H.T
    return m[:, :2] / m[:, 2:3]
