"""Point correspondences along a paired fibre (paper III.C): the one place a matcher is chosen.

Two matchers, each its own module, both on the skeletons smoothed and resampled at one pixel
of arc length and both returning pixel pairs ordered along C1's fibre:

- `recon.correspond.epipolar` (default): each C1 point where its epipolar line crosses the
  same fibre in C2, with a fallback where the fibre runs along the epipolar lines;
- `recon.correspond.curvature`: the paper's pairing of peaks and troughs of the smoothed
  k-curvature, the segments between them divided into equal sections.
"""

from __future__ import annotations

import numpy as np

from recon.correspond import curvature, epipolar
from recon.correspond.config import FiberCorrespondence
from recon.params import CorrespondConfig

__all__ = ["FiberCorrespondence", "match_fiber", "match_fibers"]


def match_fibers(
    fibers1_px: tuple[np.ndarray, ...],
    fibers2_px: tuple[np.ndarray, ...],
    P1: np.ndarray,
    P2: np.ndarray,
    config: CorrespondConfig,
    *,
    pixel_size_um: float,
    t_c_px: np.ndarray,
    sigma1_px: tuple[np.ndarray, ...] | None = None,
    sigma2_px: tuple[np.ndarray, ...] | None = None,
) -> tuple[FiberCorrespondence | None, ...]:
    """Pair the points of each fibre seen in C1 and C2 (partners ordered the same way).

    Parameters
    ----------
    fibers1_px, fibers2_px : (K1, 2), (K2, 2) skeleton pixels of each fibre in C1 and C2.
    P1, P2 : (3, 4) camera matrices of C1 and C2 in one frame (for the epipolar geometry).
    config : matcher choice and parameters.
    pixel_size_um : µm per pixel, converting the µm parameters to samples.
    t_c_px : (2,) the C1 -> C2 translation, for the first guess of the epipolar matcher.
    sigma1_px, sigma2_px : per fibre (K,) the 1-sigma uncertainty of each centreline point
        (`recon.centreline`), weighing the epipolar matcher's height fits; None: all alike.

    Returns
    -------
    Per fibre the pairs, or None when fewer than ``config.min_pairs`` could be made.
    """
    if config.matcher == "curvature":
        return tuple(
            curvature.match_fiber(
                np.asarray(f1, float), np.asarray(f2, float), config, pixel_size_um=pixel_size_um
            )
            for f1, f2 in zip(fibers1_px, fibers2_px, strict=True)
        )
    return epipolar.match_fibers(
        fibers1_px, fibers2_px, P1, P2, config, pixel_size_um=pixel_size_um, t_c_px=t_c_px,
        sigma1_px=sigma1_px, sigma2_px=sigma2_px,
    )  # fmt: skip


def match_fiber(
    fiber1_px: np.ndarray,
    fiber2_px: np.ndarray,
    P1: np.ndarray,
    P2: np.ndarray,
    config: CorrespondConfig,
    *,
    pixel_size_um: float,
    t_c_px: np.ndarray,
) -> FiberCorrespondence | None:
    """Pair the points of one fibre alone (its own crossings give its plane); see `match_fibers`."""
    return match_fibers((fiber1_px,), (fiber2_px,), P1, P2, config, pixel_size_um=pixel_size_um,
                        t_c_px=t_c_px)[0]  # fmt: skip
