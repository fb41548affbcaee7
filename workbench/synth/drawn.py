"""Drawn bond images: smooth strokes with known centrelines, for tests and the benchmark.

Unlike `workbench.synth.bond` (projected 3D fibres with a calibration), these are 2D drawings
of the five topologies the preprocessing tells apart (`CASES`). Strokes are smooth curves
drawn thick and anti-aliased with cv2, each with a brightness that varies along it (as crossed
polarizers make a fibre's brightness follow its direction), blurred, on a dark uneven
background, with shot-like noise and small bright specks kept away from the strokes. Sizes are
given at full resolution (2452 x 2056, about 2.45 µm/px) and multiplied by ``scale``; the true
stroke centrelines come back with the image so callers can measure against them.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

FULL_SHAPE = (2056, 2452)  # (rows, cols)
FULL_PIXEL_UM = 6000.0 / 2452
CASES = ("cross", "t-junction", "separate", "triple", "border")
_SUB = 4  # sub-pixel bits for cv2 drawing


@dataclass(frozen=True)
class BondImage:
    """A rendered test image and the strokes it was drawn from."""

    image: np.ndarray  # (H, W) uint8
    strokes_px: tuple[np.ndarray, ...]  # each (K, 2) float64 [u, v] centreline, end to end
    widths_px: tuple[float, ...]
    pixel_size_um: float
    case: str
    legal: bool


def curve(
    start: np.ndarray, end: np.ndarray, bend: float, *, wiggle: float = 0.0, n: int = 200
) -> np.ndarray:
    """Return a smooth curve from ``start`` to ``end`` bowed sideways by ``bend`` px, (n, 2)."""
    start, end = np.asarray(start, float), np.asarray(end, float)
    s = np.linspace(0.0, 1.0, n)[:, None]
    normal = np.array([-(end - start)[1], (end - start)[0]]) / np.linalg.norm(end - start)
    offset = bend * 4 * s * (1 - s) + wiggle * np.sin(3 * np.pi * s) * s * (1 - s) * 4
    return start + s * (end - start) + offset * normal


def render(
    strokes_px: list[np.ndarray],
    widths_px: list[float],
    rng: np.random.Generator,
    *,
    shape: tuple[int, int],
    peak_dn: list[float] | None = None,
    blur_px: float = 1.5,
    noise_dn: float = 2.5,
    background_dn: float = 12.0,
    n_specks: int = 12,
    speck_max_px: float = 10.0,
) -> np.ndarray:
    """Render bright strokes on a dark uneven background; return a (H, W) uint8 image."""
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w]
    phase = rng.uniform(0, 2 * np.pi, 2)
    image = background_dn * (
        0.6 + 0.25 * np.sin(xx / w * 2.5 + phase[0]) + 0.15 * np.cos(yy / h * 3.1 + phase[1])
    )
    image = image.astype(np.float64)
    peaks = peak_dn or [float(rng.uniform(110, 200)) for _ in strokes_px]
    occupied = np.zeros(shape, np.uint8)
    for stroke, width, peak in zip(strokes_px, widths_px, peaks, strict=True):
        layer = np.zeros(shape, np.uint8)
        seg = np.diff(stroke, axis=0)
        angle = np.arctan2(seg[:, 1], seg[:, 0])
        # Crossed polarizers: brightness follows sin^2(2 phi) of the local direction, never zero.
        level = peak * (0.45 + 0.55 * np.sin(2 * (angle + 0.3)) ** 2)
        pts = np.round(stroke * (1 << _SUB)).astype(np.int32)
        thick = max(1, round(width))
        for i in range(len(seg)):
            cv2.line(
                layer,
                (int(pts[i, 0]), int(pts[i, 1])),
                (int(pts[i + 1, 0]), int(pts[i + 1, 1])),
                int(min(255, level[i])),
                thick,
                cv2.LINE_AA,
                _SUB,
            )
        image = np.maximum(image, layer.astype(np.float64))
        cv2.polylines(occupied, [pts], False, 255, thick + 60, cv2.LINE_8, _SUB)
    for _ in range(n_specks):
        r = rng.uniform(1.0, speck_max_px / 2)
        for _try in range(20):
            c = rng.uniform([r + 2, r + 2], [w - r - 2, h - r - 2])
            if not occupied[int(c[1]), int(c[0])]:
                disc = np.zeros(shape, np.uint8)
                cv2.circle(disc, (int(c[0]), int(c[1])), max(1, round(r)), 255, -1, cv2.LINE_AA)
                image = np.maximum(image, disc * rng.uniform(40, 160) / 255.0)
                break
    if blur_px > 0:
        image = cv2.GaussianBlur(image, (0, 0), blur_px)
    image = image + rng.normal(0.0, noise_dn, shape) + rng.poisson(image * 0.05) - image * 0.05
    return np.clip(np.round(image), 0, 255).astype(np.uint8)


def make_case(
    case: str, rng: np.random.Generator, *, scale: float = 0.5, noise_dn: float = 2.5
) -> BondImage:
    """Draw one test image of ``case`` (one of `CASES`) at ``scale`` of full resolution."""
    h, w = round(FULL_SHAPE[0] * scale), round(FULL_SHAPE[1] * scale)
    centre = np.array([w, h]) / 2 + rng.normal(0, 0.05, 2) * [w, h]
    widths = [float(rng.uniform(8, 16) * scale) for _ in range(3)]

    def arm(angle: float, length: float) -> np.ndarray:
        return centre + length * np.array([np.cos(angle), np.sin(angle)])

    a0 = rng.uniform(0, np.pi)
    # Shallower crossings of wide strokes part the two branch points by more than W.
    cross_angle = rng.uniform(np.deg2rad(55), np.deg2rad(125))
    size = min(h, w)
    la = rng.uniform(0.25, 0.42, 2) * size
    lb = rng.uniform(0.25, 0.42, 2) * size
    fa = curve(arm(a0, la[0]), arm(a0 + np.pi, la[1]), rng.normal(0, 0.06) * size)
    b0 = a0 + cross_angle
    fb = curve(arm(b0, lb[0]), arm(b0 + np.pi, lb[1]), rng.normal(0, 0.06) * size)
    legal = case == "cross"
    strokes = [fa, fb]
    if case == "t-junction":
        foot = fa[len(fa) // 2]
        tip = foot + lb[0] * np.array([np.cos(b0), np.sin(b0)])
        strokes = [fa, curve(foot, tip, rng.normal(0, 0.04) * size)]
    elif case == "separate":
        shift = np.array([np.cos(a0 + np.pi / 2), np.sin(a0 + np.pi / 2)]) * 0.2 * size
        strokes = [
            curve(arm(a0, la[0]) - shift, arm(a0 + np.pi, la[1]) - shift, 0.0),
            curve(arm(a0, la[0]) + shift, arm(a0 + np.pi, la[1]) + shift, 0.0),
        ]
    elif case == "triple":
        c0 = b0 + rng.uniform(0.35, 0.6) * (np.pi - cross_angle)
        strokes.append(curve(arm(c0, 0.35 * size), arm(c0 + np.pi, 0.35 * size), 0.0))
    elif case == "border":
        strokes[0] = curve(arm(a0, 2.0 * size), arm(a0 + np.pi, la[1]), 0.0)
    elif case != "cross":
        raise ValueError(f"unknown case {case!r}")
    image = render(strokes, widths[: len(strokes)], rng, shape=(h, w), noise_dn=noise_dn)
    return BondImage(
        image=image,
        strokes_px=tuple(strokes),
        widths_px=tuple(widths[: len(strokes)]),
        pixel_size_um=FULL_PIXEL_UM / scale,
        case=case,
        legal=legal,
    )
