"""Render a synthetic bond through the rig's exact cameras, as the microscope would see it.

Each fibre is drawn anti-aliased from the exact distance of every pixel centre to its projected
centre line, brighter the closer its direction is to 45 degrees from the polarizer (crossed
polarizers: I = I0 * (b + (1 - b) * sin^2(2 phi))). An upper fibre covers a lower one but lets
a fraction of its light through, so the overlap is brighter than either fibre, never a hole.
Dust specks, a dark uneven background, Gaussian optical blur, shot and read noise follow; the
`SynthConfig` degradations add vignetting, off-axis leakage, a lighting ramp, hot pixels and
saturated clusters (all off by default).
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy.spatial import KDTree

from recon.camera import pixel_size_um, project
from recon.io.calib import CAMERAS
from recon.io.truth import Truth
from workbench.synth.bond import (
    Look,
    Speck,
    SyntheticBond,
    SyntheticFiber,
    bond_truth,
    rotate_bond,
)
from workbench.synth.rig import SyntheticRig


def render_pair(
    bond: SyntheticBond, rig: SyntheticRig, rng: np.random.Generator, *, alpha_rad: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Render the C1 and C2 images of ``bond`` after the stage turned by ``alpha_rad``.

    Parameters
    ----------
    bond : the bond at its own stage angle (see `rotate_bond`).
    rig : the platform whose exact stage-frame camera matrices are used.
    rng : generator for the sensor noise (the only randomness of rendering).
    alpha_rad : further stage turn, counter-clockwise seen from above.

    Returns
    -------
    Two (H, W) uint8 images, C1 then C2.
    """
    turned = rotate_bond(bond, alpha_rad) if alpha_rad else bond
    return render_image(turned, rig, "C1", rng), render_image(turned, rig, "C2", rng)


def render_at_angle(
    bond: SyntheticBond, rig: SyntheticRig, rng: np.random.Generator, alpha_rad: float
) -> tuple[np.ndarray, np.ndarray, Truth]:
    """Render the bond after a stage turn by ``alpha_rad``; return C1, C2 and the turned truth."""
    turned = rotate_bond(bond, alpha_rad)
    c1, c2 = render_pair(turned, rig, rng)
    return c1, c2, bond_truth(turned, rig)


def render_image(
    bond: SyntheticBond, rig: SyntheticRig, camera: str, rng: np.random.Generator
) -> np.ndarray:
    """Render one camera's (H, W) uint8 image of ``bond`` at its stage angle."""
    width, height = rig.image_size
    P = rig.P_stage[camera]
    look = bond.look
    coarse = look.background_dn[CAMERAS.index(camera)].astype(np.float32)
    canvas = cv2.resize(coarse, (width, height), interpolation=cv2.INTER_CUBIC)
    np.maximum(canvas, 1.0, out=canvas)
    for speck in bond.specks:
        _draw_speck(canvas, speck, P)
    for fiber in bond.fibers:
        _draw_fiber(canvas, fiber, P, look.transmission, look.polarizer_rad)
    sigma_px = look.blur_sigma_um / pixel_size_um(P, np.zeros(3))
    canvas = cv2.GaussianBlur(canvas, (0, 0), sigma_px, borderType=cv2.BORDER_REFLECT)
    _illuminate(canvas, look)
    variance = np.maximum(canvas, 0.0) / np.float32(look.gain_e_per_dn)
    variance += np.float32(look.read_noise_dn**2)
    clean = canvas.copy() if look.saturated_spots else canvas
    canvas += rng.standard_normal(canvas.shape, dtype=np.float32) * np.sqrt(variance)
    image = np.clip(np.rint(canvas), 0, 255).astype(np.uint8)
    _sensor_defects(image, clean, look, rng)
    return image


def _illuminate(canvas: np.ndarray, look: Look) -> None:
    """Vignetting, off-axis polarizer leakage and a lighting ramp over ``canvas`` (in place).

    The optical axis is taken at the image centre; ``r`` runs from 0 there to 1 at a corner.
    """
    if not (look.vignetting or look.corner_background_dn or np.any(look.gradient_dn)):
        return
    height, width = canvas.shape
    u = (np.arange(width, dtype=np.float32) - (width - 1) / 2) / np.float32(width)
    v = (np.arange(height, dtype=np.float32) - (height - 1) / 2) / np.float32(width)
    r2 = (u[None, :] ** 2 + v[:, None] ** 2) / np.float32(u[0] ** 2 + v[0] ** 2)
    if look.vignetting:
        canvas *= 1.0 - np.float32(look.vignetting) * r2
    if look.corner_background_dn:
        canvas += np.float32(look.corner_background_dn) * r2
    gu, gv = (np.float32(g) for g in look.gradient_dn)
    if gu or gv:
        ramp = gu * u[None, :] + gv * v[:, None]
        canvas += ramp - ramp.min()


def _sensor_defects(
    image: np.ndarray, clean: np.ndarray, look: Look, rng: np.random.Generator
) -> None:
    """Hot pixels and saturated clusters (half of them where the noise-free image is bright)."""
    height, width = image.shape
    if look.hot_pixel_fraction:
        n = round(look.hot_pixel_fraction * image.size)
        flat = rng.choice(image.size, n, replace=False)
        image.flat[flat] = np.maximum(image.flat[flat], rng.integers(30, 256, n)).astype(np.uint8)
    if not look.saturated_spots:
        return
    bright = np.flatnonzero(clean.ravel() > 60.0)
    for k in range(look.saturated_spots):
        if k % 2 == 0 and bright.size:
            flat = int(bright[rng.integers(bright.size)])
            row, col = divmod(flat, width)
        else:
            row, col = int(rng.integers(height)), int(rng.integers(width))
        size = rng.integers(1, 4, 2)
        image[row : row + size[0], col : col + size[1]] = 255


def _draw_fiber(
    canvas: np.ndarray,
    fiber: SyntheticFiber,
    P: np.ndarray,
    transmission: float,
    polarizer_rad: float,
) -> None:
    """Composite one fibre over ``canvas`` (float32, in place)."""
    height, width = canvas.shape
    line = fiber.centerline_um
    tangent = np.gradient(line[:, :2], axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    normal = np.c_[-tangent[:, 1], tangent[:, 0], np.zeros(len(line))]
    centre_px = project(P, line)
    half_px = np.linalg.norm(project(P, line + normal * fiber.width_um / 2) - centre_px, axis=1)
    pad = float(half_px.max()) + 2.0
    x0 = max(int(np.floor(centre_px[:, 0].min() - pad)), 0)
    y0 = max(int(np.floor(centre_px[:, 1].min() - pad)), 0)
    x1 = min(int(np.ceil(centre_px[:, 0].max() + pad)) + 1, width)
    y1 = min(int(np.ceil(centre_px[:, 1].max() + pad)) + 1, height)
    if x1 <= x0 or y1 <= y0:
        return
    near = np.zeros((y1 - y0, x1 - x0), np.uint8)
    pts = np.round((centre_px - [x0, y0]) * 16).astype(np.int32)
    cv2.polylines(
        near, [pts], False, 1, thickness=2 * int(np.ceil(pad)) + 1, lineType=cv2.LINE_8, shift=4
    )
    rows, cols = np.nonzero(near)
    pixels = np.c_[cols + x0, rows + y0].astype(np.float64)
    nearest = np.asarray(KDTree(centre_px).query(pixels)[1], dtype=np.intp)
    dist = np.full(len(pixels), np.inf)
    for first in (nearest - 1, nearest):
        seg = np.clip(first, 0, len(line) - 2)
        dist = np.minimum(dist, _segment_distance(pixels, centre_px[seg], centre_px[seg + 1]))
    # Box-filter coverage of a pixel by a band of half-width h at distance d from its middle.
    cover = np.clip(half_px[nearest] + 0.5 - dist, 0.0, 1.0).astype(np.float32)
    keep = cover > 0
    rows, cols, cover, nearest = rows[keep] + y0, cols[keep] + x0, cover[keep], nearest[keep]
    phi = np.arctan2(tangent[:, 1], tangent[:, 0]) - polarizer_rad
    level = (
        fiber.brightness_dn
        * fiber.texture
        * (fiber.floor + (1.0 - fiber.floor) * np.sin(2.0 * phi) ** 2)
    )
    under = canvas[rows, cols]
    canvas[rows, cols] = under * (1.0 - cover * (1.0 - transmission)) + cover * level[nearest]


def _segment_distance(q: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of points ``q`` (K, 2) to segments ``a``-``b`` (K, 2 each)."""
    ab = b - a
    t = np.clip(
        np.einsum("ij,ij->i", q - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12),
        0.0,
        1.0,
    )
    return np.linalg.norm(q - (a + t[:, None] * ab), axis=1)


def _draw_speck(canvas: np.ndarray, speck: Speck, P: np.ndarray) -> None:
    """Composite one opaque dust speck over ``canvas`` (float32, in place)."""
    height, width = canvas.shape
    outline = project(P, np.c_[speck.outline_um, np.zeros(len(speck.outline_um))])
    x0 = max(int(np.floor(outline[:, 0].min())) - 2, 0)
    y0 = max(int(np.floor(outline[:, 1].min())) - 2, 0)
    x1 = min(int(np.ceil(outline[:, 0].max())) + 3, width)
    y1 = min(int(np.ceil(outline[:, 1].max())) + 3, height)
    if x1 <= x0 or y1 <= y0:
        return
    mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
    pts = np.round((outline - [x0, y0]) * 16).astype(np.int32)
    cv2.fillPoly(mask, [pts], 255, cv2.LINE_AA, shift=4)
    alpha = mask.astype(np.float32) / 255.0
    region = canvas[y0:y1, x0:x1]
    region *= 1.0 - alpha
    region += alpha * np.float32(speck.brightness_dn)
