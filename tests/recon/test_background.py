"""Background and noise from the image itself; T = "auto"; a bond under uneven light."""

import cv2
import numpy as np
import pytest

from recon.analyse import analyse_image, prepare_image
from recon.background import area_bin, estimate_background
from recon.errors import ImageError, InputError
from recon.params import PreprocessConfig
from tests.recon._images import curve, make_case

PAPER = PreprocessConfig(T=30, background="none", defects_k_sigma=0.0, denoise_um=0.0)


def _light(shape: tuple[int, int], ramp_dn: float, corner_dn: float) -> np.ndarray:
    """A lighting ramp along the columns plus an r^2 rise to the corners (float64, DN)."""
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w]
    r2 = ((xx - (w - 1) / 2) ** 2 + (yy - (h - 1) / 2) ** 2) / (
        ((w - 1) / 2) ** 2 + ((h - 1) / 2) ** 2
    )
    return 4.0 + ramp_dn * xx / (w - 1) + corner_dn * r2


def test_background_and_noise_of_a_lit_field_with_thin_bright_fibres():
    rng = np.random.default_rng(5)
    shape = (600, 720)
    light = _light(shape, 30.0, 25.0)
    image = light + rng.normal(0.0, 2.0, shape)
    # Three fibres 6 px wide at 150 DN, crossing mid-frame: they must not lift the background.
    fibres = np.zeros(shape)
    for start, end in (((40, 80), (680, 520)), ((60, 560), (700, 40)), ((360, 10), (360, 590))):
        line = curve(np.array(start, float), np.array(end, float), 30.0)
        for u, v in line.astype(int):
            fibres[max(v - 3, 0) : v + 3, max(u - 3, 0) : u + 3] = 150.0
    image = np.clip(np.rint(np.maximum(image, fibres)), 0, 255).astype(np.uint8)
    got = estimate_background(image, pixel_size_um=2.5)
    level = got.level_dn()
    assert level.shape == shape and level.dtype == np.float32
    # Within a DN of the light everywhere (corners included), fibres or not.
    err = np.abs(level - light)
    assert err.max() < 2.0 and np.percentile(err, 99) < 0.8
    assert got.noise_dn == pytest.approx(2.0, rel=0.1)
    corrected = got.subtract(image)
    assert corrected.dtype == np.uint8
    assert np.median(corrected[fibres == 0]) <= 1
    assert np.median(np.abs(corrected - (150.0 - light))[fibres > 0]) < 1.0


def test_bond_under_a_steep_background_is_legal_with_correction_and_several_objects_without():
    drawn = make_case("cross", np.random.default_rng(11), scale=0.5)
    # Light rising steeply towards the corners only (70 DN there, under 8 DN where the bond is).
    r2 = (_light(drawn.image.shape, 0.0, 1.0) - 4.0) ** 3
    lit = drawn.image.astype(np.float64) + 70.0 * r2
    image = np.clip(np.rint(lit), 0, 255).astype(np.uint8)
    # The paper's T = 30 over the bright corners: each corner is an object of its own.
    assert analyse_image(image, PAPER, pixel_size_um=drawn.pixel_size_um).reason == (
        "several-objects"
    )
    assert analyse_image(drawn.image, PAPER, pixel_size_um=drawn.pixel_size_um).reason is None
    got = analyse_image(image, PreprocessConfig(), pixel_size_um=drawn.pixel_size_um)
    assert got.reason is None and got.bond is not None
    assert got.background == "grid" and 0.3 < got.noise_dn < 3.0
    assert got.low_dn == int(np.ceil(5.0 * got.noise_dn)) and got.threshold_dn >= got.low_dn
    # The fast flood and the literal loop still agree on the corrected image.
    literal = analyse_image(
        image, PreprocessConfig(method="literal"), pixel_size_um=drawn.pixel_size_um
    )
    assert literal.threshold_dn == got.threshold_dn
    np.testing.assert_array_equal(literal.binary, got.binary)


@pytest.mark.parametrize("background", ["grid", "none"])
def test_auto_threshold_on_pure_noise_finds_no_object(background):
    rng = np.random.default_rng(8)
    image = np.clip(np.rint(rng.normal(20.0, 4.0, (400, 500))), 0, 255).astype(np.uint8)
    config = PreprocessConfig(background=background)
    got = analyse_image(image, config, pixel_size_um=2.5)
    assert got.reason == "no-object"
    # The noise is that of the smoothed image, the threshold k of them above the background.
    prepared = prepare_image(image, config, pixel_size_um=2.5)
    noise, low = prepared.noise_dn, prepared.low_dn
    assert got.noise_dn == noise and 0.5 < noise < 4.0
    assert low == int(np.ceil((20.0 if background == "none" else 0.0) + 5.0 * noise))


def test_paper_mode_thresholds_the_image_as_it_is():
    image = np.zeros((50, 60), np.uint8)
    image[20:23, 5:55] = 100
    got = prepare_image(image, PAPER, pixel_size_um=2.5)
    assert got.walk is image and got.image is image and got.defects_replaced == 0
    assert got.noise_dn is None and got.low_dn == 30


def test_bad_settings_and_images_are_named():
    with pytest.raises(InputError, match="key 'T'"):
        PreprocessConfig(T=0)
    with pytest.raises(InputError, match="key 'background'"):
        PreprocessConfig(background="median")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="key 'k_sigma'"):
        PreprocessConfig(k_sigma=0.0)
    with pytest.raises(ImageError, match="2D uint8"):
        estimate_background(np.zeros((10, 10), np.float32), pixel_size_um=2.5)
    with pytest.raises(InputError, match="pixel size"):
        estimate_background(np.zeros((10, 10), np.uint8), pixel_size_um=0.0)


def test_area_bin_equals_opencv_area_resize():
    rng = np.random.default_rng(3)
    for factor in (2, 3, 4, 5, 8):
        # Odd widths (rows not on 4-byte boundaries), sizes not a multiple of the factor, a
        # strided view; uniform values give every remainder of the block sums, halves included.
        for h, w in ((64, 64), (37, 101), (203, 157), (24, 17)):
            image = rng.integers(0, 256, (h, w), dtype=np.uint8)
            for view in (image, image[:, 1:], image[::-1]):
                hb, wb = view.shape[0] // factor, view.shape[1] // factor
                want = cv2.resize(
                    view[: hb * factor, : wb * factor], (wb, hb), interpolation=cv2.INTER_AREA
                )
                np.testing.assert_array_equal(area_bin(view, factor), want)
    # Ties: blocks whose sum is an odd or even number of halves round to even, as OpenCV.
    ties = np.zeros((4, 16), np.uint8)
    ties[0, 0:4], ties[0, 4:8], ties[0, 8:12] = (2, 0, 0, 0), (6, 0, 0, 0), (8, 0, 0, 0)
    np.testing.assert_array_equal(area_bin(ties, 4), [[0, 0, 0, 0]])  # 2/16, 6/16, 8/16
    ties[1, 4] = 18  # 24/16 = 1.5
    np.testing.assert_array_equal(area_bin(ties, 4), [[0, 2, 0, 0]])
