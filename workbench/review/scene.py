"""The 3D review scene like the paper's Fig. 4 (e), rendered off-screen with PyVista.

The scene shows the bond in the pose the grippers meet it: after the stage move of
``result.json`` (xy shift, then the turn about the calibrated stage axis: a point X goes to
R(X + s)), so the primary fibre runs along frame N's y axis and the secondary point lies on
the west (-x) side. There the jaws are drawn as the rig holds them: the north and south
grippers close along x across the primary fibre, the west gripper along y across the
secondary one. A bond without a plan is shown as detected.

Core functions build `SceneGeometry` (numpy only); `build_plotter` turns it into a PyVista
plotter at the edge, as the style guide asks.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from grasp.align import turn_points
from workbench.review import palette
from workbench.review.bond import ReviewBond, grasp_section_um
from workbench.review.files import write_rgb_png

VIEWS = ("top", "side", "oblique")
JAW_GAP_UM = 15.0  # free space between a jaw plate and the fibre surface, each side
JAW_PLATE_UM = (25.0, 250.0)  # plate thickness across the fibre and height above it
DEFAULT_WIDTH_UM = 30.0  # tube width when the binary image gave none (paper: 20-40 µm)


@dataclass(frozen=True)
class Jaw:
    """One gripper's two jaw plates as boxes (xmin, xmax, ymin, ymax, zmin, zmax) in µm."""

    gripper: str  # "N", "S" or "W"
    boxes: tuple[tuple[float, ...], tuple[float, ...]]


@dataclass(frozen=True)
class SceneGeometry:
    """Everything the 3D scene draws, in the shown pose (µm)."""

    fibers_um: dict[str, np.ndarray]  # "A", "B" -> (N, 3)
    widths_um: dict[str, float]
    bond_point_um: np.ndarray | None  # (3,)
    sections_um: dict[str, np.ndarray] = field(default_factory=dict)  # "N", "S", "W" -> (K, 3)
    points_um: dict[str, np.ndarray] = field(default_factory=dict)  # "N", "S", "W" -> (3,)
    jaws: tuple[Jaw, ...] = ()
    clearances: tuple[tuple[str, np.ndarray, float], ...] = ()  # (name, centre (3,), radius)
    truth_um: tuple[np.ndarray, ...] = ()
    multiview_um: tuple[np.ndarray, ...] = ()
    aligned: bool = False  # True when shown after the stage move
    z_factor: float = 1.0  # z drawn this many times its true scale (the side view)


def stage_move_of(bond: ReviewBond) -> tuple[np.ndarray, float] | None:
    """The result's stage move as (xy shift (3,), turn rad), or None without a plan.

    A result without ``stage_move`` (no stage axis in its calibration) turns by ``alpha_rad``
    alone.
    """
    r = bond.result
    if r.grasp is None:
        return None
    if r.stage_move is not None:
        dx, dy = (float(v) for v in r.stage_move["xy_shift_um"])
        return np.array([dx, dy, 0.0]), float(r.stage_move["alpha_rad"])
    if r.alpha_rad is None:
        return None
    return np.zeros(3), float(r.alpha_rad)


def scene_geometry(bond: ReviewBond) -> SceneGeometry:
    """Build the scene of one bond (see the module docstring for the pose)."""
    r = bond.result
    if r.fibers_um is None:
        return SceneGeometry(fibers_um={}, widths_um={}, bond_point_um=None)
    move = stage_move_of(bond)
    stage = bond.calib.stage

    def pose(points: np.ndarray) -> np.ndarray:
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if move is None:
            return points
        shift, alpha = move
        if stage is None:
            centre = np.asarray(r.bond_point_um) + shift
            return turn_points(points + shift, alpha, centre, np.array([0.0, 0.0, 1.0]))
        return turn_points(points + shift, alpha, stage.point_um, stage.direction)

    fibers = {name: pose(f) for name, f in r.fibers_um.items()}
    widths = {name: bond.widths_um.get(name, DEFAULT_WIDTH_UM) for name in fibers}
    widths = {k: v if np.isfinite(v) else DEFAULT_WIDTH_UM for k, v in widths.items()}
    bond_point = None if r.bond_point_um is None else pose(r.bond_point_um)[0]
    params = bond.grasp_params
    truth = (
        ()
        if bond.truth is None
        else tuple(pose(f.centerline_um) for f in bond.truth.fibers.values())
    )
    multiview = (
        () if bond.multiview_um is None else tuple(pose(f) for f in bond.multiview_um.values())
    )
    if r.grasp is None or bond_point is None:
        ends = [f[[0, -1]] for f in fibers.values()]
        clearances = tuple(("d_e", e, params.d_e_um) for pair in ends for e in pair)
        return SceneGeometry(
            fibers, widths, bond_point, clearances=clearances, truth_um=truth,
            multiview_um=multiview,
        )  # fmt: skip
    primary_fiber = r.grasp["primary_fiber"]
    secondary_fiber = "B" if primary_fiber == "A" else "A"
    points = {
        "N": pose(r.grasp["primary"][0])[0],
        "S": pose(r.grasp["primary"][1])[0],
        "W": pose(r.grasp["secondary"])[0],
    }
    owner = {"N": primary_fiber, "S": primary_fiber, "W": secondary_fiber}
    sections = {
        g: grasp_section_um(fibers[owner[g]], p, params.l_grasp_um) for g, p in points.items()
    }
    jaws = tuple(
        _jaw(g, points[g], widths[owner[g]], params.l_grasp_um, across="x" if g != "W" else "y")
        for g in ("N", "S", "W")
    )
    clearances = (
        ("d_p", bond_point, params.d_p_um),
        ("d_s", bond_point, params.d_s_um),
        *(("d_a", p, params.d_a_um) for p in points.values()),
        *(("d_e", f[i], params.d_e_um) for f in fibers.values() for i in (0, -1)),
    )
    return SceneGeometry(
        fibers, widths, bond_point, sections, points, jaws, clearances, truth, multiview,
        aligned=move is not None,
    )  # fmt: skip


def _jaw(gripper: str, point: np.ndarray, width_um: float, length_um: float, *, across: str) -> Jaw:
    """Two plates either side of the fibre at ``point``, closing along ``across`` ("x"/"y")."""
    thick, height = JAW_PLATE_UM
    inner = width_um / 2 + JAW_GAP_UM
    z0, z1 = point[2] - width_um / 2, point[2] + width_um / 2 + height
    boxes = []
    for side in (-1.0, 1.0):
        lo, hi = sorted((side * inner, side * (inner + thick)))
        if across == "x":
            box = (point[0] + lo, point[0] + hi, point[1] - length_um / 2, point[1] + length_um / 2)
        else:
            box = (point[0] - length_um / 2, point[0] + length_um / 2, point[1] + lo, point[1] + hi)
        boxes.append((*box, z0, z1))
    return Jaw(gripper, (boxes[0], boxes[1]))


def exaggerate_z(geometry: SceneGeometry, factor: float) -> SceneGeometry:
    """The scene stretched ``factor`` times in z about the bond point (for the side view).

    The bond lies nearly flat (tens of µm of height over millimetres), so a side view at
    true scale shows no depth; the jaws and clearances keep their true size.
    """
    if factor == 1.0 or not geometry.fibers_um:
        return geometry
    z0 = float(_fiber_bounds(geometry)[0][2])

    def stretch(points: np.ndarray) -> np.ndarray:
        out = np.array(points, dtype=np.float64)
        out[..., 2] = z0 + factor * (out[..., 2] - z0)
        return out

    def lift(box: tuple[float, ...], z: float) -> tuple[float, ...]:
        dz = stretch(np.array([0.0, 0.0, z]))[2] - z
        return (*box[:4], box[4] + dz, box[5] + dz)

    jaws = tuple(
        Jaw(j.gripper, (lift(j.boxes[0], (j.boxes[0][4])), lift(j.boxes[1], j.boxes[1][4])))
        for j in geometry.jaws
    )
    return dataclasses.replace(
        geometry,
        fibers_um={k: stretch(v) for k, v in geometry.fibers_um.items()},
        bond_point_um=None if geometry.bond_point_um is None else stretch(geometry.bond_point_um),
        sections_um={k: stretch(v) for k, v in geometry.sections_um.items()},
        points_um={k: stretch(v) for k, v in geometry.points_um.items()},
        jaws=jaws,
        clearances=(),
        truth_um=tuple(stretch(t) for t in geometry.truth_um),
        multiview_um=tuple(stretch(t) for t in geometry.multiview_um),
        z_factor=factor,
    )


def side_exaggeration(geometry: SceneGeometry) -> float:
    """A whole z factor (1-5) making the bond's height about a sixth of its xy extent.

    Capped at 5: beyond it the drape of the fibres and the reconstruction's depth noise
    dominate the picture.
    """
    if not geometry.fibers_um:
        return 1.0
    lo, hi = _fiber_bounds(geometry)
    height, extent = float(hi[2] - lo[2]), float((hi - lo)[:2].max())
    return float(np.clip(np.round(extent / (6 * max(height, 1e-6))), 1, 5))


def build_plotter(geometry: SceneGeometry, *, size: tuple[int, int]):
    """A PyVista off-screen plotter holding the scene (white background, µm axes)."""
    os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    import pyvista as pv

    plotter = pv.Plotter(off_screen=True, window_size=list(size))
    add_scene(plotter, geometry)
    return plotter


def add_scene(plotter, geometry: SceneGeometry) -> None:
    """Add the scene's meshes, labels, legend, scale bar and axes to a PyVista plotter."""
    import pyvista as pv

    plotter.set_background("white")
    legend: list[tuple[str, tuple[int, int, int]]] = []
    for name, fiber in geometry.fibers_um.items():
        colour = palette.FIBER_A if name == "A" else palette.FIBER_B
        tube = pv.lines_from_points(fiber).tube(radius=geometry.widths_um[name] / 2, n_sides=20)
        plotter.add_mesh(tube, color=palette.hex_colour(colour), smooth_shading=True)
        legend.append((f"fibre {name} ({geometry.widths_um[name]:.0f} um)", colour))
    for lines, colour, label in (
        (geometry.truth_um, palette.TRUTH, "truth"),
        (geometry.multiview_um, palette.MULTIVIEW, "multi-view"),
    ):
        for line in lines:
            plotter.add_mesh(
                pv.lines_from_points(line), color=palette.hex_colour(colour), line_width=2
            )
        if lines:
            legend.append((label, colour))
    scale = max(geometry.widths_um.values(), default=DEFAULT_WIDTH_UM)
    if geometry.bond_point_um is not None:
        plotter.add_mesh(
            pv.Sphere(radius=0.9 * scale, center=geometry.bond_point_um), color="#333333"
        )
        legend.append(("bond point", (51, 51, 51)))
    for gripper, section in geometry.sections_um.items():
        colour = palette.hex_colour(palette.PRIMARY if gripper != "W" else palette.SECONDARY)
        if len(section) >= 2:
            plotter.add_mesh(
                pv.lines_from_points(section).tube(radius=0.75 * scale), color=colour, opacity=0.55
            )
        plotter.add_mesh(
            pv.Sphere(radius=0.8 * scale, center=geometry.points_um[gripper]), color=colour
        )
    if geometry.sections_um:
        legend += [("primary (N, S)", palette.PRIMARY), ("secondary (W)", palette.SECONDARY)]
        labels = list(geometry.points_um)
        plotter.add_point_labels(
            np.array([geometry.points_um[g] for g in labels]) + np.array([2.5, 2.5, 6.0]) * scale,
            labels, font_size=22, text_color="black", shape=None, show_points=False,
            always_visible=True,
        )  # fmt: skip
    for jaw in geometry.jaws:
        for box in jaw.boxes:
            plotter.add_mesh(pv.Box(bounds=box), color="#aaaaaa", opacity=0.5)
    if geometry.jaws:
        legend.append(("jaws", (120, 120, 120)))
    for _name, centre, radius in geometry.clearances:
        ring = pv.Circle(radius=radius, resolution=90).translate(centre, inplace=False)
        plotter.add_mesh(ring.extract_feature_edges(), color="#c8c8c8", line_width=1)
    if geometry.clearances:
        legend.append(("clearances d_p d_s d_a d_e", (120, 120, 120)))
    if legend:
        plotter.add_legend(
            [[text, palette.hex_colour(c)] for text, c in legend],
            bcolor="white", border=True, size=(0.27, 0.035 * len(legend)), loc="upper left",
            face="rectangle",
        )  # fmt: skip
    if geometry.fibers_um:
        _add_scale_bar(plotter, geometry)
    if geometry.fibers_um:
        lo, hi = _fiber_bounds(geometry)
        true_hi_z = lo[2] + (hi[2] - lo[2]) / geometry.z_factor
        ztitle = "z (um)" if geometry.z_factor == 1 else f"z (um, drawn x{geometry.z_factor:g})"
        plotter.show_bounds(
            bounds=[lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]], xtitle="x (um)", ytitle="y (um)",
            ztitle=ztitle, color="black", font_size=10, location="outer", grid=False,
            fmt="%.0f", axes_ranges=[lo[0], hi[0], lo[1], hi[1], lo[2], true_hi_z],
            n_xlabels=5, n_ylabels=5, n_zlabels=3,
        )  # fmt: skip


def scale_bar_um(extent_um: float) -> float:
    """A round scale-bar length (1, 2 or 5 x 10^k µm) of about a fifth of ``extent_um``."""
    target = max(extent_um / 5, 1.0)
    power = 10 ** np.floor(np.log10(target))
    return float(max(m * power for m in (1, 2, 5) if m * power <= target))


def _add_scale_bar(plotter, geometry: SceneGeometry) -> None:
    """A labelled black bar of round length along x, just below the bond's lowest y."""
    import pyvista as pv

    lo, hi = _fiber_bounds(geometry)
    length = scale_bar_um(float((hi - lo)[:2].max()))
    start = np.array([lo[0], lo[1] - 0.1 * max(hi[1] - lo[1], length), lo[2]])
    along = np.array([length, 0.0, 0.0])
    bar = pv.Line(start, start + along).tube(radius=max(length / 60, 1.0))
    plotter.add_mesh(bar, color="black")
    plotter.add_point_labels(
        [start + along / 2], [f"{length:g} µm"], font_size=18, text_color="black",
        shape=None, show_points=False, always_visible=True,
    )  # fmt: skip


def _fiber_bounds(geometry: SceneGeometry) -> tuple[np.ndarray, np.ndarray]:
    points = np.concatenate(list(geometry.fibers_um.values()))
    return points.min(axis=0), points.max(axis=0)


def set_view(plotter, view: str) -> None:
    """Point the camera: ``top`` down -z, ``side`` along +y, ``oblique`` from above the west."""
    if view == "top":
        plotter.view_xy()
    elif view == "side":
        plotter.view_xz()
    elif view == "oblique":
        plotter.view_isometric()
        plotter.camera.elevation = -10
    else:
        raise ValueError(f"unknown view {view!r}; expected one of {VIEWS}")
    plotter.reset_camera()
    plotter.camera.zoom(1.05)


def render_views(
    geometry: SceneGeometry, out_dir: Path, *, size: tuple[int, int], gif_frames: int
) -> dict[str, Path]:
    """Write ``top.png``, ``side.png``, ``oblique.png`` and ``turntable.gif`` into ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {"side": out_dir / "side.png"}
    side = build_plotter(exaggerate_z(geometry, side_exaggeration(geometry)), size=size)
    try:
        set_view(side, "side")
        _screenshot(side, paths["side"])
    finally:
        side.close()
    plotter = build_plotter(geometry, size=size)
    try:
        for view in ("top", "oblique"):
            set_view(plotter, view)
            paths[view] = out_dir / f"{view}.png"
            _screenshot(plotter, paths[view])
        if gif_frames > 0:
            plotter.window_size = [size[0] // 2, size[1] // 2]  # a thumbnail: 4x fewer pixels
            set_view(plotter, "oblique")
            paths["turntable"] = out_dir / "turntable.gif"
            partial = paths["turntable"].with_name(".turntable.partial.gif")
            plotter.open_gif(str(partial), fps=12)
            for _ in range(gif_frames):
                plotter.camera.azimuth += 360.0 / gif_frames
                plotter.write_frame()
    finally:
        plotter.close()  # also completes the GIF
    if gif_frames > 0:
        os.replace(partial, paths["turntable"])
    return paths


def _screenshot(plotter, path: Path) -> None:
    """Write the plotter's image to ``path`` atomically, as every workbench PNG is."""
    write_rgb_png(path, np.asarray(plotter.screenshot(return_img=True)))


def export_interactive(geometry: SceneGeometry, path: Path, *, size: tuple[int, int]) -> Path:
    """Write a self-contained vtk.js page of the scene (no server, no network needed)."""
    plotter = build_plotter(geometry, size=size)
    try:
        set_view(plotter, "oblique")
        plotter.trame.export_html(str(path))
    finally:
        plotter.close()
    return path
