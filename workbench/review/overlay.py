"""2D overlays like the paper's Fig. 4 (c, d): what the detection saw in each camera image.

On the bond's crop of each view: the binary outline, the skeleton coloured by fibre (F, F'),
end and branch points, matched correspondence points (the same colour in both views), the
grasp points reprojected with their grasp sections, and, for a refused bond, its reason drawn
where it applies.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from matplotlib import colormaps

from recon.analyse import ImageAnalysis
from recon.camera import project
from workbench.review import palette
from workbench.review.bond import ReviewBond, grasp_section_um

CORRESPONDENCE_MARKS = 24  # matched pairs marked per fibre


@dataclass(frozen=True)
class Crop:
    """The window of a full image an overlay shows, and its scale to the overlay's pixels."""

    u0: int
    v0: int
    width: int
    height: int
    scale: float  # overlay px per image px

    def to_overlay(self, uv_px: np.ndarray) -> np.ndarray:
        """Map (N, 2) image pixels [u, v] to integer overlay pixels."""
        uv = (np.asarray(uv_px, dtype=np.float64).reshape(-1, 2) - [self.u0, self.v0]) * self.scale
        return np.rint(uv).astype(np.int32)


def bond_crop(
    masks: list[np.ndarray], extra_px: np.ndarray, shape: tuple[int, int], *, max_px: int
) -> Crop:
    """The crop holding every true pixel of ``masks`` and the points ``extra_px`` (N, 2).

    A margin of a tenth of the box keeps markers off the edge; with nothing to hold, the
    whole image. The longer side is scaled to at most ``max_px``.
    """
    height, width = shape
    points = [np.argwhere(m)[:, ::-1] for m in masks if m.any()]
    if len(extra_px):
        points.append(np.asarray(extra_px).reshape(-1, 2))
    if points:
        uv = np.concatenate(points)
        lo, hi = uv.min(axis=0), uv.max(axis=0)
        pad = 0.1 * (hi - lo).max() + 20
        u0, v0 = (max(0, int(x)) for x in lo - pad)
        u1, v1 = int(min(width, hi[0] + pad)), int(min(height, hi[1] + pad))
    else:
        u0, v0, u1, v1 = 0, 0, width, height
    w, h = max(u1 - u0, 1), max(v1 - v0, 1)
    return Crop(u0, v0, w, h, min(1.0, max_px / max(w, h)) if max_px else 1.0)


def _projected_grasp(bond: ReviewBond, index: int) -> dict[str, np.ndarray]:
    """The grasp sections and bond point of `_grasp_points` in view ``index``'s pixels."""
    P = bond.calib.P[("C1", "C2")[index]][bond.result.frame]
    return {name: project(P, pts) for name, pts in _grasp_points(bond).items()}


def view_crop(bond: ReviewBond, index: int, *, max_px: int) -> Crop:
    """The crop of view ``index`` (0: C1) its overlay shows: the bond and its grasp points."""
    det = bond.detection
    view = det.views[index] if index < len(det.views) else None
    projected = _projected_grasp(bond, index)
    masks = [view.binary] if view is not None else []
    extra = np.concatenate(list(projected.values())) if projected else np.zeros((0, 2))
    return bond_crop(masks, extra, bond.images[index].shape, max_px=max_px)


def draw_overlays(bond: ReviewBond, *, max_px: int = 1200) -> tuple[np.ndarray, np.ndarray]:
    """Both views' overlays as (H, W, 3) uint8 RGB images, C1 first."""
    det = bond.detection
    fibers_px = _fibers_per_view(bond)
    out = []
    for index, image in enumerate(bond.images):
        view = det.views[index] if index < len(det.views) else None
        projected = _projected_grasp(bond, index)
        crop = view_crop(bond, index, max_px=max_px)
        canvas = _canvas(image, crop)
        if view is not None:
            _draw_view(canvas, view, fibers_px[index], crop)
        if det.correspondences is not None:
            _draw_correspondences(canvas, det.correspondences, index, crop)
        for name, uv in projected.items():
            _draw_grasp(canvas, name, uv, crop)
        _draw_caption(canvas, f"{bond.id}  C{index + 1}  {bond.label}")
        out.append(canvas)
    return out[0], out[1]


def _fibers_per_view(bond: ReviewBond) -> list[tuple[np.ndarray, np.ndarray] | None]:
    """F and F' of each view in C1's order (C2's reordered by the pairing), or None."""
    det = bond.detection
    c1 = det.views[0].bond.fibers_px if det.views and det.views[0].bond is not None else None
    c2 = det.pairing.fibers_c2_px if det.pairing is not None else None
    if c2 is None and len(det.views) > 1 and det.views[1].bond is not None:
        c2 = det.views[1].bond.fibers_px
    return [c1, c2]


def _grasp_points(bond: ReviewBond) -> dict[str, np.ndarray]:
    """Grasp sections (N, 3) keyed "N", "S", "W", and the bond point as "bond"."""
    r = bond.result
    points: dict[str, np.ndarray] = {}
    if r.bond_point_um is not None:
        points["bond"] = np.asarray(r.bond_point_um).reshape(1, 3)
    if r.grasp is None or r.fibers_um is None:
        return points
    primary_fiber = r.grasp["primary_fiber"]
    secondary_fiber = "B" if primary_fiber == "A" else "A"
    length = bond.grasp_params.l_grasp_um
    for name, point in zip(("N", "S"), r.grasp["primary"], strict=True):
        points[name] = grasp_section_um(r.fibers_um[primary_fiber], point, length)
    points["W"] = grasp_section_um(r.fibers_um[secondary_fiber], r.grasp["secondary"], length)
    return points


def _canvas(image: np.ndarray, crop: Crop) -> np.ndarray:
    window = image[crop.v0 : crop.v0 + crop.height, crop.u0 : crop.u0 + crop.width]
    size = (max(1, round(crop.width * crop.scale)), max(1, round(crop.height * crop.scale)))
    window = cv2.resize(window, size, interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(np.repeat(window[:, :, None], 3, axis=2))


def _draw_view(
    canvas: np.ndarray,
    view: ImageAnalysis,
    fibers: tuple[np.ndarray, np.ndarray] | None,
    crop: Crop,
) -> None:
    contours, _ = cv2.findContours(
        view.binary.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE
    )
    shifted = [crop.to_overlay(c.reshape(-1, 2)).reshape(-1, 1, 2) for c in contours]
    cv2.polylines(canvas, shifted, True, palette.OUTLINE, 1, cv2.LINE_AA)
    if view.reason in ("several-objects", "out-of-view"):
        for contour in shifted:
            x, y, w, h = cv2.boundingRect(contour)
            cv2.rectangle(canvas, (x - 4, y - 4), (x + w + 4, y + h + 4), palette.PROBLEM, 2)
    if fibers is not None:
        for path, colour in zip(fibers, (palette.FIBER_A, palette.FIBER_B), strict=True):
            cv2.polylines(canvas, [crop.to_overlay(path)], False, colour, 2, cv2.LINE_AA)
    elif view.graph is not None:
        for path in view.graph.paths_px:
            cv2.polylines(canvas, [crop.to_overlay(path)], False, palette.OUTLINE, 2, cv2.LINE_AA)
    if view.graph is None:
        return
    problem_ends = view.reason == "end-points"
    problem_branches = view.reason == "branch-points"
    for node in view.graph.end_nodes:
        (u, v) = crop.to_overlay(view.graph.nodes_px[node])[0]
        cv2.circle(canvas, (u, v), 6, palette.END_POINT, 2, cv2.LINE_AA)
        if problem_ends:
            cv2.circle(canvas, (u, v), 12, palette.PROBLEM, 2, cv2.LINE_AA)
    for node in view.graph.branch_nodes:
        (u, v) = crop.to_overlay(view.graph.nodes_px[node])[0]
        cv2.drawMarker(canvas, (u, v), palette.BRANCH_POINT, cv2.MARKER_DIAMOND, 12, 2)
        if problem_branches:
            cv2.circle(canvas, (u, v), 14, palette.PROBLEM, 2, cv2.LINE_AA)


def _draw_correspondences(canvas: np.ndarray, correspondences, index: int, crop: Crop) -> None:
    cmap = colormaps["viridis"]
    for corr in correspondences:
        pixels = corr.m1_px if index == 0 else corr.m2_px
        picks = np.linspace(0, len(pixels) - 1, min(CORRESPONDENCE_MARKS, len(pixels)))
        for rank, i in enumerate(np.rint(picks).astype(int)):
            rgb = tuple(int(255 * c) for c in cmap(rank / max(len(picks) - 1, 1))[:3])
            (u, v) = crop.to_overlay(pixels[i])[0]
            cv2.circle(canvas, (u, v), 5, rgb, 2, cv2.LINE_AA)  # a ring: the skeleton shows through


def _draw_grasp(canvas: np.ndarray, name: str, uv_px: np.ndarray, crop: Crop) -> None:
    pts = crop.to_overlay(uv_px)
    if name == "bond":
        cv2.drawMarker(canvas, tuple(pts[0]), palette.BOND_POINT, cv2.MARKER_TILTED_CROSS, 18, 2)
        return
    colour = palette.PRIMARY if name in ("N", "S") else palette.SECONDARY
    cv2.polylines(canvas, [pts], False, colour, 5, cv2.LINE_AA)
    centre = tuple(int(x) for x in pts[len(pts) // 2])
    cv2.circle(canvas, centre, 9, colour, 2, cv2.LINE_AA)
    cv2.putText(
        canvas, name, (centre[0] + 12, centre[1] - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.8, colour, 2
    )


def _draw_caption(canvas: np.ndarray, text: str) -> None:
    scale = max(0.5, canvas.shape[1] / 1400)
    (w, h), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 2)
    cv2.rectangle(canvas, (0, 0), (w + 12, h + 14), (0, 0, 0), -1)
    cv2.putText(canvas, text, (6, h + 6), cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), 2)
