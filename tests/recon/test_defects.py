"""Hot and dead pixels without a dark frame: isolated impulses replaced by their 3x3 median."""

import cv2
import numpy as np
import pytest

from recon.analyse import analyse_image
from recon.defects import correct_defects, correct_defects_reference
from recon.errors import ImageError, InputError
from recon.params import PreprocessConfig
from tests.recon._images import make_case

NO_DEFECTS = PreprocessConfig(defects_k_sigma=0.0)


def _lit_stripes(rng: np.random.Generator, shape: tuple[int, int]) -> np.ndarray:
    """Blurred bright bands on a dark field with shot and read noise (6 e-/DN, 1.5 DN), uint8."""
    light = np.full(shape, 8.0)
    light[40:60, :] = 160.0
    light[:, 100:115] = np.maximum(light[:, 100:115], 90.0)
    light = cv2.GaussianBlur(light, (0, 0), 1.2)
    noisy = rng.normal(light, np.sqrt(light / 6.0 + 1.5**2))
    return np.clip(np.rint(noisy), 0, 255).astype(np.uint8)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_fast_correction_equals_the_numpy_reference(seed):
    rng = np.random.default_rng(seed)
    image = _lit_stripes(rng, (130, 170))
    rows, cols = rng.integers(0, 130, 40), rng.integers(0, 170, 40)
    image[rows, cols] = rng.integers(0, 256, 40)
    got = correct_defects(image)
    assert np.array_equal(got.image, correct_defects_reference(image))
    assert got.replaced == int(np.sum(got.image != image))


def test_impulses_are_replaced_and_the_light_is_left_alone():
    rng = np.random.default_rng(4)
    shape = (300, 400)
    image = _lit_stripes(rng, shape)
    clean = image.copy()
    # Far from the edges of the bands: hot pixels on the dark field and on both bands, a
    # horizontal couplet, dead pixels on the bright band.
    hot = [(10, 10), (150, 30), (200, 300), (50, 200), (50, 350), (150, 107), (250, 20)]
    for r, c in hot:
        image[r, c] = 255
    image[120, 250:252] = 250
    dead = [(45, 30), (55, 330)]
    for r, c in dead:
        image[r, c] = 0
    got = correct_defects(image)
    median = cv2.medianBlur(image, 3)
    for r, c in [*hot, (120, 250), (120, 251), *dead]:
        assert got.image[r, c] == median[r, c]
        assert abs(int(got.image[r, c]) - int(clean[r, c])) <= 20
    # Shot noise is measured per brightness: the bright band's noise is its own (160/6 + 1.5^2
    # is 5.4^2 before the median's residual), the dark field's about 1.5 DN.
    assert 1.0 < got.noise_dn[0] < 2.2 and 3.5 < got.noise_dn[160 // 16] < 7.0
    # Everything else as it was: at most a handful of noise pixels replaced.
    others = (got.image != image).sum() - len(hot) - 2 - len(dead)
    assert 0 <= others <= 10


def test_a_clean_image_passes_through_unchanged_and_bad_input_is_named():
    image = np.full((40, 50), 30, np.uint8)
    got = correct_defects(image)
    assert got.replaced == 0 and got.image is image
    with pytest.raises(ImageError):
        correct_defects(image.astype(np.float32))
    with pytest.raises(InputError, match="key 'k_sigma'"):
        correct_defects(image, k_sigma=0.0)
    with pytest.raises(InputError, match="key 'defects_k_sigma'"):
        PreprocessConfig(defects_k_sigma=-1.0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_clean_bond_keeps_its_mask(seed):
    drawn = make_case("cross", np.random.default_rng(seed), scale=1.0)
    off = analyse_image(drawn.image, NO_DEFECTS, pixel_size_um=drawn.pixel_size_um)
    on = analyse_image(drawn.image, PreprocessConfig(), pixel_size_um=drawn.pixel_size_um)
    assert on.reason is None and off.reason is None
    assert on.threshold_dn == off.threshold_dn
    # Tolerance: 0.5 % of the mask's pixels differ (measured: under 0.2 %).
    assert np.sum(on.binary ^ off.binary) <= 0.005 * off.binary.sum()
    assert on.defects_replaced < 1e-4 * drawn.image.size


def _hot_pixels_beside_the_crossing(drawn, offset_px: float) -> np.ndarray:
    """The image with hot pixels (255) outside both edges of all four arms, 10-30 µm out."""
    fa, fb = drawn.strokes_px
    gaps = np.linalg.norm(fa[:, None] - fb[None], axis=2)
    centre = fa[np.unravel_index(np.argmin(gaps), gaps.shape)[0]]
    image = drawn.image.copy()
    for j, (stroke, width) in enumerate(zip(drawn.strokes_px, drawn.widths_px, strict=True)):
        t = np.linspace(0, len(stroke) - 1, 4000)
        dense = np.c_[np.interp(t, np.arange(len(stroke)), stroke[:, 0]),
                      np.interp(t, np.arange(len(stroke)), stroke[:, 1])]  # fmt: skip
        tangent = np.gradient(dense, axis=0)
        normal = np.c_[-tangent[:, 1], tangent[:, 0]] / np.linalg.norm(tangent, axis=1)[:, None]
        from_centre = np.linalg.norm(dense - centre, axis=1)
        middle = int(np.argmin(from_centre))
        for beyond_um in (10.0, 20.0, 30.0):
            target = drawn.widths_px[1 - j] / 2 + beyond_um / drawn.pixel_size_um
            for arm in (np.arange(middle, len(dense)), np.arange(middle)):
                k = arm[np.argmin(np.abs(from_centre[arm] - target))]
                for side in (-1, 1):
                    u, v = dense[k] + side * normal[k] * (width / 2 + offset_px)
                    image[round(v), round(u)] = 255
    return image


@pytest.mark.parametrize("seed", [4, 9])
def test_hot_pixels_beside_the_crossing_are_legal_only_with_the_correction(seed):
    drawn = make_case("cross", np.random.default_rng(seed), scale=1.0)
    image = _hot_pixels_beside_the_crossing(drawn, 8.0)
    um = drawn.pixel_size_um
    clean = analyse_image(drawn.image, PreprocessConfig(), pixel_size_um=um)
    # Without it the hot pixels hold the walk at T, where they hang on the arms' halo and the
    # thinning grows spurs to them: five or more end points.
    without = analyse_image(image, NO_DEFECTS, pixel_size_um=um)
    assert without.reason == "end-points" and without.threshold_dn < clean.threshold_dn // 2
    got = analyse_image(image, PreprocessConfig(), pixel_size_um=um)
    assert got.reason is None and got.bond is not None
    assert got.defects_replaced >= 24
    # As if there had been none.
    assert got.threshold_dn == clean.threshold_dn
    assert np.sum(got.binary ^ clean.binary) <= 0.005 * clean.binary.sum()


@pytest.mark.parametrize("background", ["grid", "none"])
def test_auto_threshold_on_pure_noise_with_hot_pixels_finds_no_object(background):
    rng = np.random.default_rng(12)
    image = np.clip(np.rint(rng.normal(20.0, 3.0, (400, 500))), 0, 255).astype(np.uint8)
    flat = rng.choice(image.size, 400, replace=False)  # 2e-3 of the pixels, ten times the rig's
    image.flat[flat] = rng.integers(120, 256, flat.size)
    got = analyse_image(image, PreprocessConfig(background=background), pixel_size_um=2.5)
    assert got.reason == "no-object"
    assert got.defects_replaced >= 390
    # The same hot pixels left in are blobs above T, all smaller than D: trash, no object either.
    assert analyse_image(image, PreprocessConfig(background=background, defects_k_sigma=0.0),
                         pixel_size_um=2.5).reason == "no-object"  # fmt: skip
