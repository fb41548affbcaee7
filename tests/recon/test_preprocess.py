"""Iterative threshold (III.A): the one-pass flood equals the literal loop; hand-made trees."""

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from recon.errors import InputError
from recon.preprocess import (
    background_distance,
    clean_mask,
    fill_holes,
    fill_holes_reference,
    threshold_fast,
    threshold_literal,
)
from tests.recon._images import curve, render


def _two_peaks() -> np.ndarray:
    """Two bright squares (100 and 120 DN) joined by a 50 DN bridge, on 0 DN."""
    image = np.zeros((20, 40), np.uint8)
    image[5:15, 3:13] = 100
    image[5:15, 27:37] = 120
    image[9:11, 13:27] = 50
    return image


def test_hand_made_tree_stops_at_the_first_split_not_the_last_single_level():
    # Counts: 1 up to 50 (joined), 2 from 51 to 100, 1 again from 101 to 120, 0 above: the
    # count is not monotone, so a bisection could land on 120; the walk stops at 51.
    for run in (threshold_fast, threshold_literal):
        got = run(_two_peaks(), low_dn=30, diameter_px=1)
        assert got.reason is None
        assert got.threshold_dn == 50 and got.single_max_dn == 50
        assert got.stable_levels == 50 - 30 + 1
        assert got.levels_walked == 51 - 30
        np.testing.assert_array_equal(got.binary, _two_peaks() >= 50)
    counts = threshold_fast(_two_peaks(), low_dn=30, diameter_px=1).counts
    assert (counts[:30] == -1).all()
    assert (counts[30:51] == 1).all() and (counts[51:101] == 2).all()
    assert (counts[101:121] == 1).all() and (counts[121:] == 0).all()


def test_variants_differ_on_a_fragment_below_d():
    image = _two_peaks()
    image[9:11, 13:27] = 95  # the bridge holds up to 95
    image[4, 30] = 90  # a neck to ...
    image[3, 30] = 200  # ... a one-pixel spike off the right square's top edge
    # At 91 the spike detaches: the paper's rule stops there; ignoring fragments below D = 5
    # the walk goes on until the bridge breaks at 96 into two squares, each >= D.
    for run in (threshold_fast, threshold_literal):
        paper = run(image, low_dn=30, diameter_px=5, variant="paper")
        small = run(image, low_dn=30, diameter_px=5, variant="ignore-small", arm_px=5)
        assert paper.threshold_dn == 90 and paper.binary[3, 30]
        assert small.threshold_dn == 95 and not small.binary[3, 30]
        assert small.binary[9, 20] and small.binary[6, 6] and small.binary[6, 30]


def test_arm_guard_stops_before_a_short_arm_breaks_off():
    # A bright bar (150 DN) with a short dim arm (60 DN, 12 px long) and a long bright arm.
    image = np.zeros((60, 120), np.uint8)
    image[28:32, 10:110] = 150
    image[10:28, 60:63] = 150
    image[32:34, 30:33] = 60  # a dim neck to ...
    image[34:46, 30:33] = 200  # ... a short bright arm: 12 px, below D = 30
    plain = threshold_fast(image, low_dn=30, diameter_px=30, variant="ignore-small", arm_px=30)
    guarded = threshold_fast(image, low_dn=30, diameter_px=30, variant="ignore-small", arm_px=8)
    paper = threshold_fast(image, low_dn=30, diameter_px=30, variant="paper")
    # Without the guard the walk runs past 60 and the arm is lost.
    assert plain.threshold_dn == 150 and not plain.binary[40, 31]
    # With it (and in the paper's rule) the walk stops where the arm would break off.
    assert guarded.threshold_dn == 60 and guarded.binary[40, 31]
    assert paper.threshold_dn == 60
    for got, arm in ((plain, 30), (guarded, 8)):
        lit = threshold_literal(image, diameter_px=30, variant="ignore-small", arm_px=arm)
        assert lit.threshold_dn == got.threshold_dn


def test_reasons_at_the_low_threshold():
    image = np.zeros((50, 80), np.uint8)
    image[20:23, 20:23] = 200  # a speck: diameter 3 < D
    assert _assert_same(image, diameter_px=10).reason == "no-object"
    image[10:12, 5:40] = 100
    got = _assert_same(image, diameter_px=10)
    assert got.reason is None and not got.binary[21, 21]  # trash removed at T
    image[30:32, 40:75] = 100
    several = _assert_same(image, diameter_px=10)
    assert several.reason == "several-objects" and several.stable_levels == 0
    assert several.binary[11, 20] and several.binary[31, 60] and not several.binary[21, 21]
    image[30:32, 40:80] = 100
    image[10:12, 5:40] = 0
    border = _assert_same(image, diameter_px=10)
    assert border.reason == "out-of-view" and border.binary[31, 79]


def test_margin_keeps_inside_the_stable_range():
    fast = threshold_fast(_two_peaks(), low_dn=30, diameter_px=1, margin_dn=8)
    lit = threshold_literal(_two_peaks(), low_dn=30, diameter_px=1, margin_dn=8)
    assert fast.threshold_dn == lit.threshold_dn == 42 and fast.single_max_dn == 50
    np.testing.assert_array_equal(fast.binary, lit.binary)
    assert threshold_fast(_two_peaks(), low_dn=30, diameter_px=1, margin_dn=99).threshold_dn == 30


def _random_image(seed: int) -> np.ndarray:
    """Crossing strokes, specks and blurred noise: a component tree with many splits."""
    rng = np.random.default_rng(seed)
    h, w = (int(n) for n in rng.integers(40, 110, 2))
    centre = rng.uniform([0.3 * w, 0.3 * h], [0.7 * w, 0.7 * h])
    strokes = []
    for _ in range(int(rng.integers(1, 4))):
        a = rng.uniform(0, np.pi)
        d = np.array([np.cos(a), np.sin(a)]) * rng.uniform(0.15, 0.3) * min(h, w)
        strokes.append(curve(centre - d, centre + d, rng.normal(0, 5)))
    image = render(
        strokes,
        [float(rng.uniform(2, 6)) for _ in strokes],
        rng,
        shape=(h, w),
        blur_px=float(rng.uniform(0, 1.5)),
        noise_dn=float(rng.uniform(1, 12)),
        n_specks=int(rng.integers(0, 6)),
        speck_max_px=4,
    )
    texture = cv2.GaussianBlur(rng.normal(0, 30, (h, w)), (0, 0), 1.0)
    return np.clip(image + texture * (image > 40), 0, 255).astype(np.uint8)


def _assert_same(image, **kwargs):
    fast = threshold_fast(image, **kwargs)
    lit = threshold_literal(image, **kwargs)
    assert fast.reason == lit.reason
    assert fast.threshold_dn == lit.threshold_dn
    assert fast.single_max_dn == lit.single_max_dn
    assert fast.stable_levels == lit.stable_levels
    assert fast.levels_walked == lit.levels_walked
    np.testing.assert_array_equal(fast.binary, lit.binary)
    known = lit.counts >= 0
    np.testing.assert_array_equal(fast.counts[known], lit.counts[known])
    return lit


@settings(max_examples=60, deadline=None, derandomize=True)
@given(
    seed=st.integers(0, 2**31),
    low_dn=st.integers(10, 60),
    diameter_px=st.integers(1, 30),
    arm_px=st.integers(1, 30),
    margin_dn=st.integers(0, 4),
    variant=st.sampled_from(["paper", "ignore-small"]),
    level_fraction=st.sampled_from([1.0, 0.5, 0.3]),
)
def test_fast_threshold_equals_the_literal_loop(
    seed, low_dn, diameter_px, arm_px, margin_dn, variant, level_fraction
):
    _assert_same(
        _random_image(seed),
        low_dn=low_dn,
        diameter_px=diameter_px,
        arm_px=arm_px,
        margin_dn=margin_dn,
        variant=variant,
        level_fraction=level_fraction,
    )


def test_level_fraction_keeps_a_level_between_t_and_the_highest_single_one():
    # One object from 30 to 50 (the bridge), split above: halfway is 40, a quarter 35.
    for run in (threshold_fast, threshold_literal):
        half = run(_two_peaks(), low_dn=30, diameter_px=1, level_fraction=0.5)
        assert half.single_max_dn == 50 and half.threshold_dn == 40
        np.testing.assert_array_equal(half.binary, _two_peaks() >= 40)
        quarter = run(_two_peaks(), low_dn=30, diameter_px=1, level_fraction=0.25, margin_dn=2)
        assert quarter.threshold_dn == 33
    with pytest.raises(InputError, match="level_fraction"):
        threshold_fast(_two_peaks(), level_fraction=1.5)


@pytest.mark.parametrize("variant", ["paper", "ignore-small"])
def test_fast_equals_literal_on_fixed_seeds_that_walk(variant):
    walked = []
    for seed in range(40):
        lit = _assert_same(_random_image(seed), low_dn=30, diameter_px=12, variant=variant)
        walked.append(lit.levels_walked)
    # The generator must exercise the walk, not stop at T.
    assert np.mean(np.array(walked) >= 3) > 0.5


def test_clean_mask_fills_small_holes_keeps_big_ones_and_never_splits():
    mask = np.zeros((80, 120), bool)
    mask[10:70, 10:110] = True
    mask[20:23, 20:23] = False  # 9 px hole
    mask[30:60, 60:100] = False  # 1200 px hole
    got = clean_mask(mask, hole_area_px=50, smooth_sigma_px=0)
    assert got[21, 21] and not got[45, 80]
    np.testing.assert_array_equal(got[30:60, 60:100], False)
    # Two blobs joined by a one-pixel neck: smoothing would cut it, so it is not applied.
    neck = np.zeros((40, 80), bool)
    neck[10:30, 5:35] = True
    neck[10:30, 45:75] = True
    neck[20, 35:45] = True
    smooth = clean_mask(neck, hole_area_px=0, smooth_sigma_px=3)
    np.testing.assert_array_equal(smooth, neck)
    # A ragged edge is smoothed: one-pixel bumps and notches on a straight edge go.
    ragged = np.zeros((40, 80), bool)
    ragged[10:30, 10:70] = True
    ragged[9, 20:60:8] = True
    ragged[29, 24:64:8] = False
    out = clean_mask(ragged, hole_area_px=0, smooth_sigma_px=2)
    assert not out[9].any() and out[10:30, 16:64].all()


def test_fill_holes_equals_the_labelling_of_the_background():
    # Thresholded smooth noise: masks riddled with holes of every size, some touching each
    # other diagonally (two holes for 4-connectivity), inside a zero border.
    sizes = []
    for seed in range(30):
        rng = np.random.default_rng(seed)
        field = cv2.GaussianBlur(rng.normal(0, 1, (90, 130)), (0, 0), 1.0 + seed % 4)
        mask = np.zeros((92, 132), np.uint8)
        mask[1:-1, 1:-1] = field > np.quantile(field, 0.3)
        for area in (0, 1, 5, 40, 10_000):
            got = fill_holes(mask, area)
            np.testing.assert_array_equal(got, fill_holes_reference(mask, area))
            assert got.dtype == np.uint8 and ((got == 0) | (got == 1)).all()
        _, labels, stats, _ = cv2.connectedComponentsWithStats(1 - mask, connectivity=4)
        sizes += [a for i, a in enumerate(stats[:, cv2.CC_STAT_AREA]) if i not in (0, labels[0, 0])]
    # The masks hold holes both below and above every area tried.
    assert min(sizes) == 1 and sum(1 < a <= 40 for a in sizes) > 20 and max(sizes) > 40


def test_dense_image_takes_the_opencv_labelling_and_still_matches():
    # An object covering most of the frame (not a bond, but legal input) and textured inside,
    # so the walk above T has splits to find.
    rng = np.random.default_rng(5)
    image = np.zeros((100, 100), np.uint8)
    inner = cv2.GaussianBlur(rng.uniform(40, 220, (90, 90)), (0, 0), 2.0)
    image[5:95, 5:95] = np.clip(inner, 31, 255).astype(np.uint8)
    for variant in ("paper", "ignore-small"):
        lit = _assert_same(image, diameter_px=10, variant=variant)
        assert lit.reason is None and lit.levels_walked >= 3


@pytest.mark.parametrize("seed", range(6))
def test_distance_over_the_bounding_box_equals_the_whole_image_transform(seed):
    rng = np.random.default_rng(seed)
    mask = np.zeros((120, 160), np.uint8)
    for _ in range(3):  # thick random strokes, some running off the image's edges
        p, q = rng.integers(-20, 180, 2), rng.integers(-20, 180, 2)
        cv2.line(mask, (int(p[0]), int(p[1])), (int(q[0]), int(q[1])), 1, int(rng.integers(3, 25)))
    whole = cv2.distanceTransform(mask, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    distance = background_distance(mask > 0)
    v, u = np.mgrid[0:120, 0:160]
    points = np.c_[u.ravel(), v.ravel()].astype(float)
    np.testing.assert_allclose(distance.at(points), whole.ravel(), rtol=1e-6)  # float32 ulps
    assert background_distance(np.zeros((5, 5), bool)).at(np.array([[2.0, 2.0]]))[0] == 0.0
