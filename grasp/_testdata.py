"""Synthetic bonds for tests and benchmarks: two curved fibres crossing on a plane."""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d

from recon.camera import project, triangulate
from recon.io.calib import Calibration
from recon.types import Fibers3D

LIFT_UM = 25.0  # how far the top fibre rises over the bottom one at the crossing


def crossing_fibers(
    *,
    centre_um: tuple[float, float, float] = (0.0, 0.0, 0.0),
    angle_a_rad: float = 0.0,
    angle_b_rad: float = np.pi / 2,
    extent_a_um: tuple[float, float] = (1000.0, 1000.0),
    extent_b_um: tuple[float, float] = (1000.0, 1000.0),
    curvature_a_per_um: float = 0.0,
    curvature_b_per_um: float = 0.0,
    spacing_um: float = 5.0,
    frame: str = "N",
) -> Fibers3D:
    """Return fibres A and B crossing at ``centre_um``, B lifted over A near the crossing.

    Each fibre starts ``extent[0]`` µm (along its chord direction) before the crossing and ends
    ``extent[1]`` after it, bending sideways by ``curvature * t**2 / 2`` at ``t`` µm; A lies on
    the plane z = centre z. The bond point is halfway between the two fibres at the crossing.
    """
    centre = np.asarray(centre_um, dtype=np.float64)
    a = _fiber(centre, angle_a_rad, extent_a_um, curvature_a_per_um, spacing_um, lift=False)
    b = _fiber(centre, angle_b_rad, extent_b_um, curvature_b_per_um, spacing_um, lift=True)
    return Fibers3D(
        frame=frame,
        fiber_a_um=a,
        fiber_b_um=b,
        bond_point_um=centre + np.array([0.0, 0.0, LIFT_UM / 2]),
    )


def random_fibers(rng: np.random.Generator, *, spacing_um: float = 5.0) -> Fibers3D:
    """Draw a bond of two fibres 1-4 mm long crossing at 40-140 degrees, gently curved."""
    length_a, length_b = rng.uniform(1000.0, 4000.0, size=2)
    split_a, split_b = rng.uniform(0.2, 0.8, size=2)
    angle_a = rng.uniform(0, np.pi)
    return crossing_fibers(
        centre_um=(*rng.uniform(-300.0, 300.0, size=2), rng.uniform(-50.0, 50.0)),
        angle_a_rad=angle_a,
        angle_b_rad=angle_a + np.deg2rad(rng.uniform(40.0, 140.0)),
        extent_a_um=(length_a * split_a, length_a * (1 - split_a)),
        extent_b_um=(length_b * split_b, length_b * (1 - split_b)),
        curvature_a_per_um=rng.normal(0.0, 2e-4),
        curvature_b_per_um=rng.normal(0.0, 2e-4),
        spacing_um=spacing_um,
    )


def _fiber(centre, angle, extent, curvature, spacing, *, lift: bool) -> np.ndarray:
    # |dP/dt| <= 1 + |curvature| * |t|, so this many samples keeps them <= spacing apart.
    stretch = 1.0 + abs(curvature) * max(extent)
    t = np.linspace(-extent[0], extent[1], int(np.ceil(sum(extent) * stretch / spacing)) + 1)
    u = np.array([np.cos(angle), np.sin(angle), 0.0])
    v = np.array([-np.sin(angle), np.cos(angle), 0.0])
    points = centre + t[:, None] * u + (curvature * t**2 / 2)[:, None] * v
    if lift:
        points[:, 2] += LIFT_UM * np.exp(-((t / 150.0) ** 2))
    return points


def moved(fibers: Fibers3D, transform: np.ndarray, frame: str) -> Fibers3D:
    """Return the bond mapped by a (4, 4) rigid transform into ``frame``."""

    def apply(points: np.ndarray) -> np.ndarray:
        return points @ transform[:3, :3].T + transform[:3, 3]

    return Fibers3D(
        frame=frame,
        fiber_a_um=apply(fibers.fiber_a_um),
        fiber_b_um=apply(fibers.fiber_b_um),
        bond_point_um=apply(fibers.bond_point_um[None, :])[0],
    )


def simulate_reconstruction(
    calib: Calibration,
    points_um: np.ndarray,
    rng: np.random.Generator,
    *,
    noise_px: float,
    frame: str = "N",
) -> np.ndarray:
    """Triangulate a polyline back from its two projections disturbed by smooth pixel noise.

    The noise is white noise smoothed along the polyline (Gaussian, 8 vertices) and scaled to
    ``noise_px`` RMS per view, like the correspondence errors of a stereo reconstruction; a
    single point gets white noise.

    Returns
    -------
    (N, 3) the reconstructed points in ``frame``.
    """
    P1, P2 = calib.camera_pair(frame)
    pixels = []
    for P in (P1, P2):
        noise = rng.normal(0.0, 1.0, (len(points_um), 2))
        if len(points_um) > 1:
            noise = gaussian_filter1d(noise, 8.0, axis=0, mode="nearest")
            noise /= float(noise.std())
        pixels.append(project(P, points_um) + noise_px * noise)
    return triangulate(P1, P2, pixels[0], pixels[1])
