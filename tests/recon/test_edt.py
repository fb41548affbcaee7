"""The exact distance transform: the same whatever OpenCV's thread count, and exact."""

import cv2
import numpy as np

from recon.edt import distance_to_background_px


def _mask(seed, shape=(700, 900)):
    rng = np.random.default_rng(seed)
    mask = np.zeros(shape, np.uint8)
    for _ in range(25):
        a = tuple(int(v) for v in rng.integers(0, shape[1], 2) % (shape[1], shape[0]))
        b = tuple(int(v) for v in rng.integers(0, shape[1], 2) % (shape[1], shape[0]))
        cv2.line(mask, a, b, 1, int(rng.integers(5, 40)))
    return mask


def test_the_distances_do_not_depend_on_opencv_s_threads_and_the_setting_is_kept():
    mask = _mask(1)
    before = cv2.getNumThreads()
    results = {}
    try:
        for threads in (1, 2, 4):
            cv2.setNumThreads(threads)
            results[threads] = distance_to_background_px(mask)
            assert cv2.getNumThreads() == threads
    finally:
        cv2.setNumThreads(before)
    assert np.array_equal(results[1], results[2]) and np.array_equal(results[1], results[4])
    # OpenCV's own call on its threads rounds differently: what this module exists for.
    cv2.setNumThreads(4)
    try:
        threaded = cv2.distanceTransform(mask, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    finally:
        cv2.setNumThreads(before)
    assert np.abs(threaded - results[1]).max() < 1e-4


def test_the_distance_is_the_exact_euclidean_one_to_the_nearest_zero_pixel():
    mask = _mask(2, (60, 80))
    zeros = np.argwhere(mask == 0)
    ones = np.argwhere(mask == 1)
    exact = np.sqrt(((ones[:, None, :] - zeros[None]) ** 2).sum(2).min(1))
    got = distance_to_background_px(mask)[ones[:, 0], ones[:, 1]]
    np.testing.assert_allclose(got, exact, rtol=1e-6)
    assert (distance_to_background_px(mask)[mask == 0] == 0).all()
