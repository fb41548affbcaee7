"""Sensor defects without a dark frame: hot and dead pixels, replaced by their 3x3 median.

A hot pixel is one photosite whose dark current (or a stuck bit) makes it far brighter than the
light falling on it; a dead one reads too dark. Without a dark frame (the dataset's
``flat_field`` removes them when it has one) they reach the threshold as single-pixel impulses.
On the background they are trash below D, but one on a fibre's edge near the crossing becomes a
bump on the mask after the denoising, and the thinning grows a spur to it.

The optics cannot make such an impulse: the point spread function's sigma is at least 2.5 µm
(1 px at full resolution), so every detail of the light covers a 3x3 neighbourhood and stays
close to that neighbourhood's median, however bright it is. A pixel further than ``k_sigma``
noise levels from the median of its 3x3 window is therefore a defect and takes that median
(the "cosmetic correction" of astronomical imaging); every other pixel is left as it is. The
median of the window is unmoved by up to four defects in it (a couplet of hot pixels included).
A clean image comes out all but unchanged: on rendered clean bonds 100-500 of the 5 million
pixels of a frame are replaced, on the sharpest stretches of fibre edges and specks, and the
mask moves by under 0.2 % of its pixels (tests/recon/test_defects.py).

The noise is that of the residual itself (image minus its 3x3 median), robustly (the median
absolute residual x 1.4826, read off histograms with the integer bins taken as intervals: 8-bit
residuals of a dark, clean image are mostly 0, 1 and 2 DN), and per band of brightness of the
median: shot noise grows with the light (a fibre at 150 DN and 6 e-/DN has 5 DN of it, the
dark background 1-2 DN of read noise), so one limit for the whole image would take the noise of
bright fibres for defects. A band with fewer than `MIN_BAND_PIXELS` sampled pixels (a fibre's
blurred edge spans the bands between the background and the fibre thinly) takes its variance
interpolated linearly between the measured bands around it (shot noise's variance is linear in
the light), or the nearest measured band's beyond them; the noise never falls as the light
rises (the bands' running maximum).

``k_sigma = 6`` flags essentially no pixel of Gaussian noise (a one-sided chance of 1e-9), and
an impulse it leaves on the background (at most 6 sigma) is harmless: the 2.5 µm denoising (a
Gaussian of 1 px at full resolution) keeps 0.16 of a pixel at its centre, so the impulse adds
at most 1.0 sigma there, while it lowers the noise to 0.28 sigma and T = "auto" sits 5 of
those, 1.4 sigma, above the background. On a fibre's edge such an impulse moves the edge by a
small fraction of a pixel.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from recon.errors import ImageError, InputError

MAD_TO_SIGMA = 1.4826  # sigma of a normal distribution per median absolute deviation
BAND_DN = 16
"""Width of the brightness bands (of the 3x3 median) with a noise level of their own (DN)."""
MIN_BAND_PIXELS = 200
"""Fewest sampled pixels of a band whose noise is measured (else interpolated between bands)."""
SAMPLE_ROW_STEP = 4
"""Every this many rows are sampled for the noise (a quarter of a frame is plenty)."""
_SIGMA_FLOOR_DN = 0.5  # the 8-bit rounding: no image is known better than this


@dataclass(frozen=True)
class DefectCorrection:
    """An image with its isolated defective pixels replaced, and what was done."""

    image: np.ndarray  # (H, W) uint8, the corrected image (the input itself when none replaced)
    replaced: int  # pixels replaced by their 3x3 median
    noise_dn: np.ndarray  # (256 // BAND_DN,) robust sigma of image minus median, per band (DN)
    limit_dn: np.ndarray  # (256,) uint8, a pixel whose median is at this level is replaced
    # when it differs from the median by at least this much (DN)


def correct_defects(image_u8: np.ndarray, *, k_sigma: float = 6.0) -> DefectCorrection:
    """Replace every pixel more than ``k_sigma`` noise levels from its 3x3 median by the median.

    Parameters
    ----------
    image_u8 : (H, W) uint8 image.
    k_sigma : the limit in robust standard deviations of the residual (module docstring).

    Returns
    -------
    DefectCorrection
    """
    if not isinstance(image_u8, np.ndarray) or image_u8.ndim != 2 or image_u8.dtype != np.uint8:
        got = getattr(image_u8, "dtype", type(image_u8).__name__)
        shape = getattr(image_u8, "shape", "?")
        raise ImageError(None, f"expected a 2D uint8 image, got {got} of shape {shape}")
    if not (np.isfinite(k_sigma) and k_sigma > 0):
        raise InputError(None, f"expected a positive number, got {k_sigma!r}", key="k_sigma")
    median = cv2.medianBlur(image_u8, 3)
    residual = cv2.absdiff(image_u8, median)
    noise = _band_noise(median[::SAMPLE_ROW_STEP], residual[::SAMPLE_ROW_STEP])
    limit = _limits(noise, k_sigma)
    # The dark bands' limit is the lowest (the noise never falls with the light): only the few
    # pixels beyond it are looked up against their own band's.
    _, candidates = cv2.threshold(residual, float(limit[0]) - 0.5, 255, cv2.THRESH_BINARY)
    found = cv2.findNonZero(candidates)  # None when there is none
    if found is None:
        return DefectCorrection(image_u8, 0, noise, limit)
    points = np.asarray(found, dtype=np.intp).reshape(-1, 2)
    cols, rows = points[:, 0], points[:, 1]
    level = np.asarray(median[rows, cols], dtype=np.uint8)
    flagged = residual[rows, cols] >= np.take(limit, level)
    replaced = int(np.count_nonzero(flagged))
    if replaced == 0:
        return DefectCorrection(image_u8, 0, noise, limit)
    out = image_u8.copy()
    out[rows[flagged], cols[flagged]] = level[flagged]
    return DefectCorrection(out, replaced, noise, limit)


def correct_defects_reference(image_u8: np.ndarray, *, k_sigma: float = 6.0) -> np.ndarray:
    """`correct_defects`'s image written out in numpy: the reference of its equivalence test.

    The 3x3 median with the edge pixels repeated outside the image (OpenCV's border for the
    median), the residual's median from its counts with the bins taken as intervals.
    """
    image = np.asarray(image_u8)
    padded = np.pad(image, 1, mode="edge")
    h, w = image.shape
    stack = np.stack([padded[r : r + h, c : c + w] for r in range(3) for c in range(3)])
    median = np.median(stack, axis=0).astype(np.uint8)
    residual = np.abs(image.astype(np.int16) - median.astype(np.int16))
    band = median[::SAMPLE_ROW_STEP] // BAND_DN
    sampled = residual[::SAMPLE_ROW_STEP]
    measured, variance = [], []
    for b in range(256 // BAND_DN):
        values = sampled[band == b]
        if values.size >= MIN_BAND_PIXELS:
            counts = np.bincount(values, minlength=256).astype(np.float64)
            measured.append(b)
            variance.append(max(MAD_TO_SIGMA * _median_of_counts(counts), _SIGMA_FLOOR_DN) ** 2)
    if measured:
        all_bands = np.arange(256 // BAND_DN)
        noise = np.maximum.accumulate(np.sqrt(np.interp(all_bands, measured, variance)))
    else:
        noise = np.full(256 // BAND_DN, _SIGMA_FLOOR_DN)
    limit = k_sigma * noise[median // BAND_DN]
    return np.where(residual > limit, median, image).astype(np.uint8)


def _band_noise(median: np.ndarray, residual: np.ndarray) -> np.ndarray:
    """Robust sigma of ``residual`` per brightness band of ``median`` (module docstring)."""
    bands = 256 // BAND_DN
    hist = cv2.calcHist([median, residual], [0, 1], None, [bands, 256], [0, 256, 0, 256])
    measured = np.flatnonzero(hist.sum(axis=1) >= MIN_BAND_PIXELS)
    if measured.size == 0:
        return np.full(bands, _SIGMA_FLOOR_DN)
    sigma = [max(MAD_TO_SIGMA * _median_of_counts(hist[b]), _SIGMA_FLOOR_DN) for b in measured]
    variance = np.interp(np.arange(bands), measured, np.square(sigma))
    return np.maximum.accumulate(np.sqrt(variance))


def _limits(noise: np.ndarray, k_sigma: float) -> np.ndarray:
    """Per median level, the least whole difference beyond ``k_sigma`` noises (uint8 LUT)."""
    # |residual| > k sigma for integers is |residual| >= floor(k sigma) + 1.
    per_band = np.minimum(np.floor(k_sigma * noise) + 1, 255).astype(np.uint8)
    return np.repeat(per_band, BAND_DN)


def _median_of_counts(counts: np.ndarray) -> float:
    total = float(counts.sum())
    cumulative = np.cumsum(counts)
    j = int(np.searchsorted(cumulative, 0.5 * total))
    below = float(cumulative[j - 1]) if j else 0.0
    lo, width = (0.0, 0.5) if j == 0 else (j - 0.5, 1.0)
    return lo + width * (0.5 * total - below) / float(counts[j])
