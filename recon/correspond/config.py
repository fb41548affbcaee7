"""What the correspondence matchers take and give: their parameters and one fibre's pairs."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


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
