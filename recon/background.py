"""The image's own background and noise level, for images without flat-field frames.

Under crossed polarizers the background is dark but not flat: stray light, vignetting and
uneven illumination add a level that changes over hundreds of µm to millimetres, tens of DN
between centre and corners on a real rig. The fibres are thin (W = 50 µm at most, Table I) and
bright, so the background is what is left at a scale well above a fibre's width once the bright
pixels are set aside:

1. bin the image by averaging to about ``bin_um`` per pixel (noise drops, fibres stay visible);
2. take the median of each ``cell_um`` square of the binned image, setting aside the pixels
   brighter than the current background by ``mask_k`` noise levels (the fibres, dust and their
   blur halo, dilated by one binned pixel); twice, the first pass without a mask;
3. cells mostly set aside (a crossing, a large speck) take the Gaussian-weighted mean of
   their neighbours' levels (normalised convolution);
4. interpolate the grid bilinearly between cell centres to full size, continuing it linearly
   beyond the outer centres.

It is a plain function of the image (`estimate_background`), for bond images and calibration
images alike; `Background.subtract` takes it off, `Background.level_dn` gives it per pixel.

The noise level is the median absolute deviation (x 1.4826) of full-resolution pixels from that
background, over a sparse lattice of background pixels (every 40 µm): per pixel, so it is the
sigma the threshold faces, whether or not the noise is spatially correlated.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import cv2
import numpy as np

from recon._binning import FACTORS, area_bin_u8
from recon.errors import ImageError, InputError

logger = logging.getLogger("fiberbond.background")

MAD_TO_SIGMA = 1.4826  # sigma of a normal distribution per median absolute deviation
_MIN_FREE = 0.3  # a cell with fewer background pixels than this share takes its neighbours'
# The noise is measured on every this many binned pixels along each axis: a 40 µm lattice,
# some 20 000 pixels of a full frame, gives the MAD to about 1 % at a quarter of the cost of
# every other one.
_NOISE_STEP = 4


@dataclass(frozen=True)
class Background:
    """An image's background level (a grid of cell medians) and noise."""

    grid_dn: np.ndarray  # (gh, gw) float32, the background at the cell centres
    shape: tuple[int, int]  # (H, W) of the image; the cells tile it exactly
    noise_dn: float  # robust standard deviation of the background pixels (DN)

    def level_dn(self) -> np.ndarray:
        """The (H, W) float32 background level at every pixel (bilinear between cells)."""
        return _upsample(self.grid_dn, self.shape)

    def subtract(self, image_u8: np.ndarray) -> np.ndarray:
        """Return ``image - background`` as uint8, clipped at 0 (darker than the background).

        The grid is rounded to whole DN and interpolated in 8 bits: a full-frame float
        interpolation and subtraction cost several times more, and half a DN is below any
        threshold used.
        """
        if image_u8.shape != self.shape:
            raise ImageError(None, f"expected a {self.shape} image, got {image_u8.shape}")
        grid = np.clip(np.rint(self.grid_dn), 0, 255).astype(np.uint8)
        return cv2.subtract(image_u8, _upsample(grid, self.shape))


def estimate_background(
    image_u8: np.ndarray,
    *,
    pixel_size_um: float,
    cell_um: float = 160.0,
    bin_um: float = 10.0,
    mask_k: float = 3.0,
) -> Background:
    """Estimate the large-scale background and the noise of one image from the image itself.

    Parameters
    ----------
    image_u8 : (H, W) uint8 image, fibres bright on a darker background.
    pixel_size_um : µm per pixel on the sample plane.
    cell_um : side of a grid cell (µm, rounded so that the cells tile the image); well above
        the fibre width W so that a cell is mostly background, well below the scale over which
        the light changes.
    bin_um : pixel size (µm) the image is binned to before the cell medians.
    mask_k : pixels brighter than the background by this many noise levels are set aside.

    Returns
    -------
    Background
    """
    image = _check(image_u8, pixel_size_um)
    h, w = image.shape
    bin_px = max(1, min(round(bin_um / pixel_size_um), h, w))
    cell_bins = max(2, round(cell_um / (bin_px * pixel_size_um)))
    gh = max(1, round(h / (cell_bins * bin_px)))
    gw = max(1, round(w / (cell_bins * bin_px)))
    shape_bins = (gh * cell_bins, gw * cell_bins)
    # Area averaging by a whole factor (`area_bin`; a fractional one is 30x slower), then a
    # small linear resampling so that whole cells tile the frame.
    binned = area_bin(image, bin_px)
    binned = cv2.resize(binned.astype(np.float32), shape_bins[::-1], interpolation=cv2.INTER_LINEAR)

    def by_cell(a: np.ndarray) -> np.ndarray:
        return a.reshape(gh, cell_bins, gw, cell_bins).transpose(0, 2, 1, 3).reshape(gh, gw, -1)

    cells = by_cell(binned)
    n = cells.shape[-1]
    # A sort of every cell costs a third of a partition at the two middle ranks (numpy's
    # vectorised sort); the two middle values are the same.
    middle = np.sort(cells, axis=-1)
    grid = 0.5 * (middle[..., (n - 1) // 2] + middle[..., n // 2])
    level_bins = _upsample(grid, shape_bins)
    step = _NOISE_STEP
    sigma_bin = _mad_sigma(binned[::step, ::step] - level_bins[::step, ::step])
    # Quantisation keeps a floor under the binned noise of a very clean image.
    bright = binned > level_bins + mask_k * max(sigma_bin, 0.3)
    bright = cv2.dilate(bright.view(np.uint8), np.ones((3, 3), np.uint8)).view(bool)
    grid, free = _cell_medians(cells, by_cell(bright), grid)
    grid = _fill(grid, free >= _MIN_FREE)
    # Per-pixel noise: the full-resolution pixels nearest the lattice's binned pixel centres.
    level_bins = _upsample(grid, shape_bins)[::step, ::step]
    rows = np.minimum(
        ((np.arange(0, shape_bins[0], step) + 0.5) * h / shape_bins[0]).astype(int), h - 1
    )
    cols = np.minimum(
        ((np.arange(0, shape_bins[1], step) + 0.5) * w / shape_bins[1]).astype(int), w - 1
    )
    resid = image[np.ix_(rows, cols)].astype(np.float32) - level_bins
    keep = ~bright[::step, ::step]
    noise = _mad_sigma(resid[keep] if keep.sum() >= 100 else resid)
    logger.debug("background %.1f-%.1f DN, noise %.2f DN", grid.min(), grid.max(), noise)
    return Background(grid_dn=grid, shape=(h, w), noise_dn=noise)


def area_bin(image_u8: np.ndarray, factor: int) -> np.ndarray:
    """Mean of every ``factor`` x ``factor`` block (uint8, rounded as `cv2.resize`'s
    ``INTER_AREA``); the compiled path for factors 4 and 8 (`recon._binning`), else OpenCV."""
    hb, wb = image_u8.shape[0] // factor, image_u8.shape[1] // factor
    if factor in FACTORS:
        return area_bin_u8(np.ascontiguousarray(image_u8), factor)
    crop = image_u8[: hb * factor, : wb * factor]
    return cv2.resize(crop, (wb, hb), interpolation=cv2.INTER_AREA)


def constant_background(image_u8: np.ndarray) -> tuple[float, float]:
    """The global background of an uncorrected image: its median and MAD noise (DN)."""
    sample = image_u8[::3, ::3].astype(np.float32)
    median = float(np.median(sample))
    return median, _mad_sigma(sample - median)


def _cell_medians(
    cells: np.ndarray, masked: np.ndarray, fallback: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Median of each cell's unmasked values (``fallback`` where none is left), unmasked share.

    Sorting with the masked values at +inf puts the unmasked ones first: one sort of all cells
    costs less than a partition per cell, and `np.nanmedian` loops in Python.
    """
    n = cells.shape[-1]
    values = np.where(masked, np.inf, cells)
    values.sort(axis=-1)
    count = n - masked.sum(axis=-1)
    lo = np.maximum((count - 1) // 2, 0)[..., None]
    hi = np.maximum(count // 2, 0)[..., None]
    med = 0.5 * (
        np.take_along_axis(values, lo, -1)[..., 0] + np.take_along_axis(values, hi, -1)[..., 0]
    )
    return np.where(count > 0, med, fallback).astype(np.float32), count / n


def _fill(grid: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Give the invalid cells the Gaussian-weighted mean of the valid ones around them.

    The weights widen (1, 3, 9 cells) until every invalid cell has valid neighbours; valid
    cells keep their own median (smoothing would flatten the curvature towards the corners).
    """
    if not valid.any():
        return np.full_like(grid, float(np.median(grid)))
    weight = valid.astype(np.float32)
    out = grid.copy()
    todo = ~valid
    for sigma in (1.0, 3.0, 9.0):
        if not todo.any():
            return out
        num = cv2.GaussianBlur(grid * weight, (0, 0), sigma, borderType=cv2.BORDER_REFLECT)
        den = cv2.GaussianBlur(weight, (0, 0), sigma, borderType=cv2.BORDER_REFLECT)
        ok = todo & (den > 0.05)
        out[ok] = num[ok] / den[ok]
        todo &= ~ok
    out[todo] = float(np.median(grid[valid]))
    return out


def _upsample(grid: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Interpolate bilinearly between cell centres to an image of ``shape`` tiled by the cells.

    Beyond the outer cell centres the level is extrapolated linearly (a ring of cells
    continued from the two inside them), not held flat: light changes fastest at the corners.
    """
    gh, gw = grid.shape
    ring = _extend(_extend(grid.astype(np.float32), 0), 1)
    if grid.dtype == np.uint8:
        ring = np.clip(np.rint(ring), 0, 255).astype(np.uint8)
    sx, sy = gw / shape[1], gh / shape[0]
    # Output pixel x samples the ring at (x + 0.5) * sx - 0.5, plus one for the ring.
    to_ring = np.array([[sx, 0, 0.5 * sx + 0.5], [0, sy, 0.5 * sy + 0.5]], np.float32)
    return cv2.warpAffine(
        ring,
        to_ring,
        (shape[1], shape[0]),
        flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
        borderMode=cv2.BORDER_REPLICATE,
    )


def _extend(grid: np.ndarray, axis: int) -> np.ndarray:
    """Add one cell at both ends of ``axis``, continuing the last two linearly."""
    first = np.take(grid, [0], axis)
    last = np.take(grid, [-1], axis)
    if grid.shape[axis] < 2:
        return np.concatenate([first, grid, last], axis)
    second = np.take(grid, [1], axis)
    before = np.take(grid, [-2], axis)
    return np.concatenate([2 * first - second, grid, 2 * last - before], axis)


def _mad_sigma(values: np.ndarray) -> float:
    values = values.ravel()
    centre = np.median(values)
    return float(MAD_TO_SIGMA * np.median(np.abs(values - centre)))


def _check(image_u8: np.ndarray, pixel_size_um: float) -> np.ndarray:
    if not isinstance(image_u8, np.ndarray) or image_u8.ndim != 2 or image_u8.dtype != np.uint8:
        got = getattr(image_u8, "dtype", type(image_u8).__name__)
        shape = getattr(image_u8, "shape", "?")
        raise ImageError(None, f"expected a 2D uint8 image, got {got} of shape {shape}")
    if not np.isfinite(pixel_size_um) or pixel_size_um <= 0:
        raise InputError(None, f"expected a positive pixel size, got {pixel_size_um!r}")
    return image_u8
