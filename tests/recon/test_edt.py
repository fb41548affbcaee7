"""Distances of mask pixels to the background: exact, and with the transform's edge rules."""

import cv2
import numpy as np

from recon.edt import background_distance_of


def _mask(seed, shape):
    rng = np.random.default_rng(seed)
    mask = np.zeros(shape, np.uint8)
    for _ in range(6):  # thick strokes, some running off the edges
        a = (int(rng.integers(-20, shape[1] + 20)), int(rng.integers(-20, shape[0] + 20)))
        b = (int(rng.integers(-20, shape[1] + 20)), int(rng.integers(-20, shape[0] + 20)))
        cv2.line(mask, a, b, 1, int(rng.integers(3, 15)))
    return mask > 0


def test_every_pixel_s_distance_is_the_exact_one_to_the_nearest_background_pixel():
    for seed in range(4):
        mask = _mask(seed, (50, 70))
        zeros, ones = np.argwhere(~mask), np.argwhere(mask)
        exact = np.sqrt(((ones[:, None, :] - zeros[None]) ** 2).sum(2).min(1))
        distance = background_distance_of(mask, (100, 200))  # pixel [0, 0] at u=100, v=200
        got = distance.at(np.c_[ones[:, 1] + 100, ones[:, 0] + 200].astype(float))
        np.testing.assert_allclose(got, exact, rtol=1e-12)
        background = distance.at(np.c_[zeros[:, 1] + 100, zeros[:, 0] + 200].astype(float))
        assert (background == 0).all()


def test_points_round_to_pixels_and_outside_or_background_is_zero():
    mask = np.zeros((9, 9), bool)
    mask[2:7, 1:8] = True  # a 5-row band: the middle row is 3 px from the background
    distance = background_distance_of(mask)
    got = distance.at(np.array([[4.4, 4.4], [4.0, 2.0], [-3.0, 4.0], [4.0, 40.0], [0.0, 0.0]]))
    np.testing.assert_array_equal(got, [3.0, 1.0, 0.0, 0.0, 0.0])
    full = background_distance_of(np.ones((4, 4), bool))  # nothing beyond the edge counts
    assert np.isinf(full.at(np.array([[1.0, 1.0]]))).all()
