"""What a real rig shows around a calibration grid: jaws, other grippers, the holder, dust, light.

The grids are glued to the gripper jaws (seed paper, Section II.A), so a calibration image shows
the jaw around and partly behind its grid: a bright, partly translucent body (40-80 DN under
crossed polarisers) whose edges cross the grid and which reaches out of view towards the
manipulator. Other grippers enter the field from its border, the glass sample holder's edge
crosses it as a faint step with a glint, and dust lies on the optics and the holder. The
illumination is uneven: a stray-light gradient and vignetting (the optics' fall-off towards
the corners, the same in every image of a camera, so a flat-field frame removes it).

Bodies are convex: the points ``q`` with ``normals @ q <= offsets`` in their own plane (µm in
a grid's plane for a jaw, pixels for everything drawn in the image), brightened through a
translucent edge ramp and a gentle texture of a few sinusoids.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from recon.calibration.grid import GridLayout


@dataclass(frozen=True)
class SceneClutter:
    """Which objects besides the grid a calibration image shows (each off by default)."""

    jaws: bool = False
    """A jaw body around and partly behind each gripper grid, reaching out of view."""
    other_grippers: int = 0
    """Jaws of other grippers entering each image from its border, away from the grid."""
    holder_edge: bool = False
    """The sample holder's edge: a faint step with a bright glint line across the image."""
    dust: int = 0
    """Dust specks per image (bright on the holder, dark on the optics), 5-150 µm."""

    @property
    def any(self) -> bool:
        """Whether anything besides the grid is drawn."""
        return self.jaws or self.other_grippers > 0 or self.holder_edge or self.dust > 0


@dataclass(frozen=True)
class Body:
    """A convex bright body: ``normals @ q <= offsets`` in its plane's units."""

    normals: np.ndarray  # (K, 2) unit outward normals
    offsets: np.ndarray  # (K,)
    level_dn: float  # grey level well inside the body
    edge: float  # width of the translucent edge ramp, in the plane's units
    waves: np.ndarray  # (M, 4): kx, ky (rad per unit), phase, relative amplitude

    def level(self, s: np.ndarray, t: np.ndarray) -> np.ndarray:
        """The body's grey level at plane points (s, t), float32, 0 outside."""
        depth = np.full(s.shape, -np.inf, dtype=np.float32)
        for (nx, ny), b in zip(self.normals, self.offsets, strict=True):
            np.maximum(depth, (nx * s + ny * t - b).astype(np.float32), out=depth)
        ramp = np.clip(-depth / np.float32(self.edge), 0.0, 1.0)
        texture = np.ones(s.shape, dtype=np.float32)
        for kx, ky, phase, amp in self.waves:
            texture += np.float32(amp) * np.sin(kx * s + ky * t + phase).astype(np.float32)
        return np.float32(self.level_dn) * ramp * texture


@dataclass(frozen=True)
class Lighting:
    """Uneven illumination of one camera: stray-light level and gradient, vignetting."""

    background_dn: float = 0.0
    """Stray-light level added everywhere, DN."""
    gradient_dn: float = 0.0
    """Rise of the stray light across the image along ``gradient_angle_rad``, DN."""
    gradient_angle_rad: float = 0.0
    vignetting: float = 0.0
    """Relative fall-off of the illumination at the image corners (0: none)."""
    centre_px: tuple[float, float] = (0.0, 0.0)
    """Centre of the vignetting, (u, v) px."""

    def additive(self, size: tuple[int, int]) -> np.ndarray | None:
        """Stray light at every pixel, (H, W) float32, or None when there is none."""
        if self.background_dn == 0 and self.gradient_dn == 0:
            return None
        width, height = size
        c, s = np.cos(self.gradient_angle_rad), np.sin(self.gradient_angle_rad)
        u = np.arange(width, dtype=np.float32)[None, :]
        v = np.arange(height, dtype=np.float32)[:, None]
        along = c * u + s * v
        lo = min(0.0, c * (width - 1)) + min(0.0, s * (height - 1))
        span = abs(c) * (width - 1) + abs(s) * (height - 1)
        ramp = (along - np.float32(lo)) / np.float32(max(span, 1.0))
        return np.float32(self.background_dn) + np.float32(self.gradient_dn) * ramp

    def gain(self, size: tuple[int, int]) -> np.ndarray | None:
        """The illumination's relative gain at every pixel, (H, W) float32, or None if flat."""
        if self.vignetting == 0:
            return None
        width, height = size
        cu, cv = self.centre_px
        u = np.arange(width, dtype=np.float32)[None, :] - np.float32(cu)
        v = np.arange(height, dtype=np.float32)[:, None] - np.float32(cv)
        corner = max(np.hypot(x - cu, y - cv) for x in (0, width - 1) for y in (0, height - 1))
        return 1.0 - np.float32(self.vignetting) * (u * u + v * v) / np.float32(corner**2)


def draw_lighting(
    rng: np.random.Generator,
    size: tuple[int, int],
    *,
    background_dn: float,
    gradient_dn: float,
    vignetting: float,
) -> Lighting:
    """One camera's lighting: the given amplitudes, a random gradient direction and centre."""
    width, height = size
    return Lighting(
        background_dn=background_dn,
        gradient_dn=gradient_dn,
        gradient_angle_rad=float(rng.uniform(0, 2 * np.pi)),
        vignetting=vignetting,
        centre_px=(
            float(width / 2 + rng.normal(0, 0.05 * width)),
            float(height / 2 + rng.normal(0, 0.05 * height)),
        ),
    )


def draw_jaw(layout: GridLayout, rng: np.random.Generator) -> Body:
    """A jaw in the grid's plane (µm from the origin dot): around the grid, edges crossing it.

    The jaw is a strip reaching from beyond the image (the manipulator's side) to a tip; the
    tip and one side cross the grid in most draws, and in some the jaw holds the whole grid.
    """
    extent = layout.pitch_um * np.array([layout.n_x - 1, layout.n_y - 1])
    centre = extent / 2
    theta = rng.uniform(0, 2 * np.pi)
    u = np.array([np.cos(theta), np.sin(theta)])  # towards the manipulator
    v = np.array([-u[1], u[0]])
    reach_u = float(np.abs(u) @ centre) + layout.origin_diameter_um
    reach_v = float(np.abs(v) @ centre) + layout.origin_diameter_um
    if rng.random() < 0.25:
        tip = reach_u + rng.uniform(100, 300)
        sides = reach_v + rng.uniform(100, 300, 2)
    else:
        tip = reach_u * rng.uniform(-0.6, 0.8)
        sides = np.array([reach_v * rng.uniform(-0.4, 0.7), reach_v + rng.uniform(100, 400)])
        sides = rng.permutation(sides)
    normals = np.stack([-u, v, -v])
    offsets = normals @ centre + np.r_[tip, sides]
    return Body(
        normals=normals,
        offsets=offsets,
        level_dn=float(rng.uniform(40, 80)),
        edge=float(rng.uniform(10, 60)),
        waves=_waves(rng, 150.0, 1500.0),
    )


def draw_other_gripper(
    rng: np.random.Generator, size: tuple[int, int], pixel_um: float, avoid_px: np.ndarray
) -> Body | None:
    """Another gripper's jaw entering the image from its border, in pixels, clear of the grid.

    Returns None when no draw of 30 keeps a pitch-wide gap to the points ``avoid_px``.
    """
    width, height = size
    for _ in range(30):
        theta = rng.uniform(0, 2 * np.pi)
        u = np.array([np.cos(theta), np.sin(theta)])  # out towards its manipulator
        v = np.array([-u[1], u[0]])
        tip = np.array([rng.uniform(0.1, 0.9) * width, rng.uniform(0.1, 0.9) * height])
        half_px = rng.uniform(150, 500) / pixel_um
        normals = np.stack([-u, v, -v])
        offsets = normals @ tip + np.r_[0.0, half_px, half_px]
        if avoid_px.size:
            depth = np.max(avoid_px @ normals.T - offsets, axis=1)
            if np.any(depth > -300.0 / pixel_um):
                continue
        return Body(
            normals=normals,
            offsets=offsets,
            level_dn=float(rng.uniform(40, 80)),
            edge=float(rng.uniform(10, 60)) / pixel_um,
            waves=_waves(rng, 150.0 / pixel_um, 1500.0 / pixel_um),
        )
    return None


def draw_holder_edge(
    rng: np.random.Generator, size: tuple[int, int], pixel_um: float
) -> np.ndarray:
    """The sample holder's edge: a faint step and a glint line crossing the image, (H, W)."""
    width, height = size
    theta = rng.uniform(0, np.pi)
    n = np.array([np.cos(theta), np.sin(theta)])
    point = np.array([rng.uniform(0.2, 0.8) * width, rng.uniform(0.2, 0.8) * height])
    u = np.arange(width, dtype=np.float32)[None, :]
    v = np.arange(height, dtype=np.float32)[:, None]
    d = np.float32(n[0]) * u + np.float32(n[1]) * v - np.float32(n @ point)
    step = np.float32(rng.uniform(5, 20)) * (d > 0)
    glint_px = np.float32(rng.uniform(3, 10) / pixel_um)
    glint = np.float32(rng.uniform(20, 50)) * np.exp(-0.5 * (d / glint_px) ** 2)
    return (step + glint).astype(np.float32)


def add_dust(
    scene: np.ndarray, rng: np.random.Generator, count: int, pixel_um: float, *, dark: bool
) -> None:
    """Draw ``count`` dust specks into ``scene`` in place: bright ones added, dark ones dimming.

    Specks are ellipses or clumps of two to four discs, 5-150 µm across, some round and of a
    dot's size on purpose: the detector must tell them from the grid by the lattice.
    """
    height, width = scene.shape
    for _ in range(count):
        size_px = rng.uniform(5, 150) / pixel_um
        centre = np.array([rng.uniform(0, width), rng.uniform(0, height)])
        r = int(np.ceil(size_px)) + 2
        x0, y0 = max(int(centre[0]) - r, 0), max(int(centre[1]) - r, 0)
        x1, y1 = min(int(centre[0]) + r + 1, width), min(int(centre[1]) + r + 1, height)
        if x1 <= x0 or y1 <= y0:
            continue
        vv, uu = np.mgrid[y0:y1, x0:x1].astype(np.float32)
        mask = np.zeros(uu.shape, dtype=bool)
        for _ in range(int(rng.integers(1, 5))):
            c = centre + rng.normal(0, 0.25 * size_px, 2)
            a = size_px / 2 * rng.uniform(0.4, 1.0)
            b = a * rng.uniform(0.3, 1.0)
            phi = rng.uniform(0, np.pi)
            du, dv = uu - c[0], vv - c[1]
            p = du * np.cos(phi) + dv * np.sin(phi)
            q = -du * np.sin(phi) + dv * np.cos(phi)
            mask |= (p / a) ** 2 + (q / b) ** 2 <= 1.0
        window = scene[y0:y1, x0:x1]
        if dark:
            window[mask] *= np.float32(rng.uniform(0.3, 0.8))
        else:
            window[mask] += np.float32(rng.uniform(20, 150))


def _waves(rng: np.random.Generator, shortest: float, longest: float) -> np.ndarray:
    """Three sinusoids of wavelengths in [shortest, longest], 15 % of amplitude together."""
    wavelength = rng.uniform(shortest, longest, 3)
    angle = rng.uniform(0, 2 * np.pi, 3)
    k = 2 * np.pi / wavelength
    amp = rng.dirichlet(np.ones(3)) * 0.15
    return np.c_[k * np.cos(angle), k * np.sin(angle), rng.uniform(0, 2 * np.pi, 3), amp]


def blur(scene: np.ndarray, sigma_px: float) -> np.ndarray:
    """The optics' Gaussian blur of a whole frame."""
    return cv2.GaussianBlur(scene, (0, 0), sigma_px) if sigma_px > 0 else scene
