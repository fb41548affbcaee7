"""Flat-field correction: a camera's gain (vignetting) and dark level divided out."""

import numpy as np
import pytest

from recon.calibration.flatfield import correct_flat_field
from recon.errors import ImageError


def test_vignetting_and_dark_level_are_divided_out():
    rng = np.random.default_rng(0)
    h, w = 40, 60
    yy, xx = np.mgrid[0:h, 0:w]
    gain = 1.0 - 0.4 * ((xx - 30) ** 2 + (yy - 20) ** 2) / (30**2 + 20**2)
    scene = rng.uniform(0, 150, (h, w))
    dark = np.full((h, w), 3.0)
    image = np.rint(dark + gain * scene).astype(np.uint8)
    flat = np.rint(dark + 200 * gain).astype(np.uint8)
    got = correct_flat_field(image, dark.astype(np.uint8), flat)
    # Back to the scene on the flat's mean gain, within the 8-bit rounding.
    want = scene * (200 * gain).mean() / 200
    assert got.dtype == np.float32
    assert np.abs(got - want).max() < 1.5


def test_dead_pixels_keep_the_dark_subtracted_value_and_sizes_must_match():
    image = np.full((4, 4), 50, np.uint8)
    dark = np.full((4, 4), 10, np.uint8)
    flat = np.full((4, 4), 110, np.uint8)
    flat[1, 2] = 10  # dead: no brighter than the dark frame
    got = correct_flat_field(image, dark, flat)
    assert got[1, 2] == 40 and got[0, 0] == pytest.approx(40.0)
    with pytest.raises(ImageError, match="do not fit"):
        correct_flat_field(image, dark[:3], flat)
    with pytest.raises(ImageError, match="nowhere brighter"):
        correct_flat_field(image, dark, dark)
