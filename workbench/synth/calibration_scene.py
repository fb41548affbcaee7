"""Synthetic calibration sequences: dot-grid images of each gripper and of a test target.

Each gripper's grid lies in a plane fixed in its manipulator's frame, slightly tilted, with its
origin at the sensor reading; it is imaged at 32 positions spread through the working volume
in x, y and z, every grid fully inside both views. The test target is a grid on the sample
plane (through the stage axis point, perpendicular to the axis), imaged at several stage
turns about the axis (counter-clockwise seen from above). Dots are rendered with an exact
area-coverage edge (anti-aliased), blurred by the optics and given shot and read noise.

With `SceneClutter` options the images also show what a real rig does (workbench.synth.clutter):
a jaw around and partly behind each gripper grid, other grippers, the sample holder's edge,
dust, and uneven light (stray-light level and gradient, vignetting); the jaw moves with its grid.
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
from recon.io.dataset import FlatFieldFrames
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
from workbench.synth.clutter import (
    Body,
    Lighting,
    SceneClutter,
    add_dust,
    blur,
    draw_holder_edge,
    draw_jaw,
    draw_lighting,
    draw_other_gripper,
)
from workbench.synth.rig import FIELD_OF_VIEW_UM, random_rig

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
    jaw: Body | None = None  # the jaw behind the grid, in the grid's plane (µm from the origin)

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
    background_dn: float = 0.0
    """Stray-light level added everywhere, DN."""
    gradient_dn: float = 0.0
    """Rise of the stray light across the image (in a random direction per camera), DN."""
    vignetting: float = 0.0
    """Relative fall-off of the illumination at the image corners (0: none)."""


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
    clutter: SceneClutter | None = None,
    lighting: Lighting | None = None,
) -> np.ndarray:
    """Render dot patterns as camera P sees them (bright on dark), (H, W) uint8.

    Only each pattern's neighbourhood is rasterised: every pixel there is mapped back onto the
    pattern's plane (the plane-to-image homography is exact), and a dot covers it by the
    pixel-wide linear ramp of its distance to the dot's edge. With clutter, a pattern's jaw or
    uneven lighting the whole frame is composed: stray light, holder edge, other grippers and
    jaws add up behind the dots, bright dust lies behind them and dark dust in front, then the
    illumination's gain, the optics' blur and the noise act on everything.
    """
    style = style or ImageStyle()
    clutter = clutter or SceneClutter()
    lighting = lighting or Lighting()
    if clutter.any or lighting != Lighting() or any(p.jaw is not None for p in patterns):
        return _render_frame(size, P, patterns, rng, style, clutter, lighting)
    width, height = size
    signal = np.zeros((height, width), dtype=np.float32)
    boxes = []
    for pattern in patterns:
        covered = _pattern_cover(signal.shape, P, pattern, style)
        if covered is None:
            continue
        cover, (y0, y1, x0, x1), _ = covered
        patch = cv2.GaussianBlur((style.peak_dn * cover).astype(np.float32), (0, 0), style.blur_px)
        signal[y0:y1, x0:x1] += patch
        boxes.append((y0, y1, x0, x1))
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
    if boxes:
        y0, x0 = min(b[0] for b in boxes), min(b[2] for b in boxes)
        y1, x1 = max(b[1] for b in boxes), max(b[3] for b in boxes)
        local = signal[y0:y1, x0:x1]
        sigma = np.sqrt(style.read_noise_dn**2 + style.gain_dn * local)
        noise = rng.standard_normal(local.shape, dtype=np.float32)
        image[y0:y1, x0:x1] = np.clip(np.rint(local + sigma * noise), 0, 255).astype(np.uint8)
    return image


def _render_frame(
    size: tuple[int, int],
    P: np.ndarray,
    patterns: list[DotPattern],
    rng: np.random.Generator,
    style: ImageStyle,
    clutter: SceneClutter,
    lighting: Lighting,
) -> np.ndarray:
    """Compose the whole frame: light, clutter, jaws, dots; then gain, blur and noise."""
    width, height = size
    scene = np.zeros((height, width), dtype=np.float32)
    stray = lighting.additive(size)
    if stray is not None:
        scene += stray
    covers = [_pattern_cover(scene.shape, P, p, style) for p in patterns]
    pixel_um = next((c[2] for c in covers if c is not None), FIELD_OF_VIEW_UM / width)
    if clutter.holder_edge:
        scene += draw_holder_edge(rng, size, pixel_um)
    u = np.arange(width, dtype=np.float32)[None, :].repeat(height, axis=0)
    v = np.arange(height, dtype=np.float32)[:, None].repeat(width, axis=1)
    dots_px = np.concatenate([project(P, p.dots_um) for p in patterns] or [np.zeros((0, 2))])
    for _ in range(clutter.other_grippers):
        body = draw_other_gripper(rng, size, pixel_um, dots_px)
        if body is not None:
            scene += body.level(u, v)
    for pattern in patterns:
        if pattern.jaw is not None:
            s, t = _plane_coordinates(P, pattern, u, v)
            scene += pattern.jaw.level(s, t)
    n_dark = int(rng.binomial(clutter.dust, 0.3)) if clutter.dust else 0
    add_dust(scene, rng, clutter.dust - n_dark, pixel_um, dark=False)
    for covered in covers:
        if covered is not None:
            cover, (y0, y1, x0, x1), _ = covered
            window = scene[y0:y1, x0:x1]
            c = cover.astype(np.float32)
            window[...] = window * (1 - c) + np.float32(style.peak_dn) * c
    add_dust(scene, rng, n_dark, pixel_um, dark=True)
    gain = lighting.gain(size)
    if gain is not None:
        scene *= gain
    scene = blur(scene, style.blur_px)
    sigma = np.sqrt(style.read_noise_dn**2 + style.gain_dn * np.maximum(scene, 0))
    noisy = scene + sigma * rng.standard_normal(scene.shape, dtype=np.float32)
    return np.clip(np.rint(noisy), 0, 255).astype(np.uint8)


def _plane_coordinates(
    P: np.ndarray, pattern: DotPattern, u: np.ndarray, v: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Grid-plane coordinates (µm from the origin dot) of pixels (u, v), float32."""
    H = np.c_[P[:, :3] @ pattern.axes.T, P[:, :3] @ pattern.origin_um + P[:, 3]]
    G = np.linalg.inv(H)
    G = (G / G[2, 2]).astype(np.float32)
    w = G[2, 0] * u + G[2, 1] * v + G[2, 2]
    return (G[0, 0] * u + G[0, 1] * v + G[0, 2]) / w, (G[1, 0] * u + G[1, 1] * v + G[1, 2]) / w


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
    style: ImageStyle | None = None,
    clutter: SceneClutter | None = None,
    flat_field: bool = False,
    extra: Mapping[str, Any] | None = None,
) -> Path:
    """Render a calibration sequence into ``out_dir``; return the path of its sequence.json.

    ``extra`` keys are added to sequence.json (the pipeline's provenance block).

    The cameras are those of the calibration ``like`` (resized by ``scale``) or of a new random
    rig. The true calibration is written beside as ``calib_true.json``; its tool offsets and
    zoom go into sequence.json to be copied into the solved calibration, since grid images
    cannot show them.

    Parameters
    ----------
    style : rendering settings; by default a 1 px blur at full size (0.5 px at least).
    clutter : jaws, other grippers, holder edge and dust to draw (default: none).
    flat_field : also write each camera's dark and flat frame (``ff/``) into sequence.json.
    """
    out = Path(out_dir)
    rng = np.random.default_rng(seed)
    if like is not None:
        truth = _scaled(read_calib(like), scale)
    else:
        truth = random_rig(rng, scale=scale).calibration()
    style = style or ImageStyle(blur_px=max(0.5, 1.0 * scale))
    clutter = clutter or SceneClutter()
    plan = plan_calibration(truth, rng, style=style)
    jaws = {f: draw_jaw(GRIPPER_LAYOUTS[f], rng) if clutter.jaws else None for f in plan.grids}
    lighting = {cam: Lighting() for cam in CAMERAS}
    if style.background_dn or style.gradient_dn or style.vignetting:
        lighting = {
            cam: draw_lighting(
                rng,
                truth.image_size,
                background_dn=style.background_dn,
                gradient_dn=style.gradient_dn,
                vignetting=style.vignetting,
            )
            for cam in CAMERAS
        }
    jobs: list[tuple[Path, str, np.ndarray, DotPattern]] = []  # image, camera, matrix, pattern
    manipulators = {}
    for frame, patterns in plan.grids.items():
        positions = []
        for i, pattern in enumerate(patterns):
            pattern = replace(pattern, jaw=jaws[frame])
            images = {c: out / frame / f"{c.lower()}_{i:02d}.png" for c in CAMERAS}
            jobs.extend((path, cam, truth.P[cam][frame], pattern) for cam, path in images.items())
            positions.append(GridPosition(plan.readings_um[frame][i], images))
        manipulators[frame] = ManipulatorSequence(frame, GRIPPER_LAYOUTS[frame], tuple(positions))
    turns = []
    for k, (angle, pattern) in enumerate(zip(plan.angles_rad, plan.target, strict=True)):
        images = {c: out / "target" / f"{c.lower()}_{k:02d}.png" for c in CAMERAS}
        jobs.extend(
            (path, cam, truth.P[cam][plan.stage_frame], pattern) for cam, path in images.items()
        )
        turns.append(StageTurn(float(angle), images))
    for folder in {path.parent for path, _, _, _ in jobs}:
        folder.mkdir(parents=True, exist_ok=True)
    # One child seed per image, so an image's noise does not depend on the worker drawing it.
    seeds = np.random.SeedSequence(seed).spawn(len(jobs))
    tasks = [
        (path, truth.image_size, P, [pattern], child, style, clutter, lighting[cam])
        for (path, cam, P, pattern), child in zip(jobs, seeds, strict=True)
    ]
    if workers > 1:
        with process_pool(workers) as pool:
            list(pool.map(_render_file, tasks, chunksize=4))
    else:
        for task in tasks:
            _render_file(task)
    frames = None
    if flat_field:
        frames = _write_flat_field(out / "ff", truth.image_size, lighting, style, rng)
    sequence = CalibrationSequence(
        image_size=truth.image_size,
        manipulators=manipulators,
        target=TargetSequence(TARGET_LAYOUT, plan.stage_frame, turns[0].images, tuple(turns)),
        tool_offsets_um=dict(truth.tool_offsets_um),
        zoom=truth.zoom,
        flat_field=frames,
        extra={
            "synth": {
                "like": None if like is None else str(like),
                "seed": seed,
                "scale": scale,
                "style": asdict(style),
                "clutter": asdict(clutter),
                "sensor_noise_um": SENSOR_NOISE_UM,
            },
            **(extra or {}),
        },
    )
    write_calib(out / "calib_true.json", replace(truth, reprojection_rms_px={}))
    return write_sequence(out / "sequence.json", sequence)


FLAT_LEVEL_DN = 200.0
FLAT_AVERAGED = 16


def _write_flat_field(
    folder: Path,
    size: tuple[int, int],
    lighting: dict[str, Lighting],
    style: ImageStyle,
    rng: np.random.Generator,
) -> dict[str, FlatFieldFrames]:
    """Each camera's dark frame and flat frame, averaged over 16 exposures as on a rig.

    The flat is a uniformly lit field under the same optics: it carries the vignetting (the
    gain) but not the stray light, which depends on the scene.
    """
    folder.mkdir(parents=True, exist_ok=True)
    width, height = size
    frames = {}
    for cam, light in lighting.items():
        gain = light.gain(size)
        level = np.full((height, width), FLAT_LEVEL_DN, np.float32)
        if gain is not None:
            level *= gain
        sigma = np.sqrt(style.read_noise_dn**2 + style.gain_dn * level) / np.sqrt(FLAT_AVERAGED)
        flat = level + sigma * rng.standard_normal(level.shape, dtype=np.float32)
        dark = (
            style.read_noise_dn
            / np.sqrt(FLAT_AVERAGED)
            * rng.standard_normal(level.shape, dtype=np.float32)
        )
        paths = FlatFieldFrames(
            folder / f"{cam.lower()}_dark.png", folder / f"{cam.lower()}_flat.png"
        )
        write_png(paths.dark, np.clip(np.rint(dark), 0, 255).astype(np.uint8))
        write_png(paths.flat, np.clip(np.rint(flat), 0, 255).astype(np.uint8))
        frames[cam] = paths
    return frames


def _render_file(task: tuple) -> None:
    path, size, P, patterns, seed, style, clutter, lighting = task
    rng = np.random.default_rng(seed)
    image = render_image(size, P, patterns, rng, style=style, clutter=clutter, lighting=lighting)
    write_png(path, image, compression=PNG_COMPRESSION, rle=True)


def _pattern_cover(
    shape: tuple[int, int], P: np.ndarray, pattern: DotPattern, style: ImageStyle
) -> tuple[np.ndarray, tuple[int, int, int, int], float] | None:
    """The dots' area coverage of each pixel near the pattern (unblurred), the rows and
    columns it spans, and the pattern's pixel size in µm; None when it is out of the image."""
    layout = pattern.layout
    H = np.c_[P[:, :3] @ pattern.axes.T, P[:, :3] @ pattern.origin_um + P[:, 3]]
    nodes = layout.index * layout.pitch_um
    dots_px = _apply_h(H, nodes)
    cell = _apply_h(H, np.array([[0.0, 0.0], [layout.pitch_um, 0.0], [0.0, layout.pitch_um]]))
    px_per_pitch = np.sqrt(abs(np.linalg.det(np.stack([cell[1] - cell[0], cell[2] - cell[0]]))))
    pix_um = layout.pitch_um / px_per_pitch
    margin = layout.origin_diameter_um / 2 / pix_um + 4 * style.blur_px + 3
    height, width = shape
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
    return cover, (int(y0), int(y1), int(x0), int(x1)), float(pix_um)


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
