"""What the correspondence matchers take and give: their parameters and one fibre's pairs."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

Matcher = Literal["epipolar", "curvature"]
Fallback = Literal["depth", "curvature"]
Centreline = Literal["profile", "skeleton"]


@dataclass(frozen=True)
class CorrespondConfig:
    """Parameters of the correspondence matchers (not in Table I; see `recon.correspond`)."""

    matcher: Matcher = "epipolar"
    """Which matcher pairs the points: "epipolar" (default, more accurate) or "curvature"."""
    centreline: Centreline = "profile"
    """Fibre centrelines matched: "profile" (sub-pixel, from the edges across each fibre in the
    grey image, `recon.centreline`) or "skeleton" (the skeleton pixels, the paper's)."""
    smooth_2d_px: float = 1.5
    """Gaussian sigma (px) smoothing each skeleton along its length before matching."""
    k_um: float = 30.0
    """Arm length k (µm) of the k-curvature, about one fibre width."""
    window_um: float = 80.0
    """Length (µm) of the Hanning window smoothing the k-curvature."""
    theta_deg: float = 4.0
    """An extreme of the curvature is kept if it differs by >= theta (deg) from the last kept."""
    epipolar_min_angle_deg: float = 10.0
    """An epipolar crossing counts only where fibre and epipolar line meet at >= this (deg)."""
    depth_sigma_um: float = 20.0
    """Gaussian sigma (µm along the fibre) of the weighted height fit of the "depth" fallback."""
    depth_min_support: float = 3.0
    """Least support of the height fit, in crossings at right angles, before interpolating."""
    depth_max_dev_um: float = 30.0
    """Crossings further than this (µm) from the fibre's sample-plane fit are outliers."""
    fallback: Fallback = "depth"
    """Where epipolar crossings are unreliable: "depth" (interpolate height) or "curvature"."""
    min_pairs: int = 20
    """Fewest pixel pairs a fibre needs; fewer gives reason "correspondence"."""


@dataclass(frozen=True)
class FiberCorrespondence:
    """Pixel pairs along one fibre, ordered along C1's fibre."""

    m1_px: np.ndarray  # (K, 2) C1 pixels
    m2_px: np.ndarray  # (K, 2) C2 pixels
    s1_px: np.ndarray  # (K,) arc length along the smoothed C1 fibre, px
    anchors: np.ndarray  # (A, 2) matched (C1, C2) sample indices the pairs were built on
    epipolar_share: float  # share of pairs placed by an epipolar crossing (0 for "curvature")
    # (K,) 1-sigma of each pair's disparity (px), the two centrelines' own sigmas in quadrature
    # (`recon.centreline`); None where the centrelines carry none (skeleton pixels).
    disparity_sigma_px: np.ndarray | None = None
