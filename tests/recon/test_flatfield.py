"""Flat-field correction with known dark and flat frames, written as PNGs and read back."""

import numpy as np
import pytest

from recon.errors import ImageError
from recon.flatfield import flat_field_from_frames, read_flat_field
from recon.io.images import read_image, write_png
from tests.recon._images import make_case


def _optics(shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """A gain falling to 0.55 at the corners with a side-to-side tilt, and a dark offset."""
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w]
    r2 = ((xx - w / 2) ** 2 + (yy - h / 2) ** 2) / ((w / 2) ** 2 + (h / 2) ** 2)
    gain = (1.0 - 0.4 * r2) * (0.95 + 0.1 * xx / w)
    # A warm sensor's offset, large enough that a gain taken from the flat without removing
    # it first is off by a fifth.
    dark = 20.0 + 15.0 * yy / h
    return gain, dark


def test_dark_and_flat_frames_restore_the_clean_image_within_the_noise(tmp_path):
    rng = np.random.default_rng(21)
    clean = make_case("cross", rng, scale=0.25, noise_dn=0.0).image.astype(np.float64)
    gain, dark = _optics(clean.shape)
    hot = rng.choice(clean.size, 40, replace=False)
    dark.flat[hot] += 120.0  # hot pixels: in the dark frame and in every image alike
    noise_dn = 1.5
    seen = clean * gain + dark + rng.normal(0.0, noise_dn, clean.shape)
    # The flat averages many exposures, so its own noise is small.
    flat = 180.0 * gain + dark + rng.normal(0.0, 0.3, clean.shape)
    flat.flat[hot] = np.minimum(flat.flat[hot], 254.0)  # a hot pixel must not saturate it
    frames = {}
    for name, value in (("image", seen), ("dark", dark), ("flat", flat)):
        u8 = np.clip(np.rint(value), 0, 255).astype(np.uint8)
        frames[name] = write_png(tmp_path / f"{name}.png", u8)
    h, w = clean.shape
    correction = read_flat_field(frames["dark"], frames["flat"], size=(w, h))
    image = read_image(frames["image"])
    corrected = correction.correct(image)
    assert corrected.dtype == np.uint8 and corrected.shape == clean.shape
    # The formula restores the scene times the mean gain; away from the hot pixels (where the
    # scene is lost under the offset's clip) the residual is the sensor noise scaled by the gain.
    want = clean * float(np.mean(180.0 * gain)) / 180.0
    keep = np.ones(clean.shape, bool)
    keep.flat[hot] = False
    resid = corrected - want

    def expected_rms(where: np.ndarray) -> float:
        return float(np.sqrt(np.mean((noise_dn * np.mean(gain) / gain[where]) ** 2) + 1 / 12))

    assert abs(np.mean(resid[keep])) < 0.2
    # Within the noise everywhere, and so on the fibres and in the darkest corners alone: the
    # background's majority would hide a gain wrong in proportion to the signal.
    fibres = keep & (clean > 60)
    corners = keep & (gain < 0.7)
    assert fibres.sum() > 1000 and corners.sum() > 1000
    for where in (keep, fibres, corners):
        assert np.sqrt(np.mean(resid[where] ** 2)) < 1.3 * expected_rms(where)
    # No error growing with the level: the fitted slope of residual against scene is ~0.
    slope = np.polyfit(want[keep], resid[keep], 1)[0]
    assert abs(slope) < 0.005
    # Uncorrected, the image is off by the vignetting and the offset: far outside the noise.
    assert np.sqrt(np.mean((image[keep] - want[keep]) ** 2)) > 5 * expected_rms(keep)


def test_bad_frames_are_refused_with_the_file_named(tmp_path):
    dark = np.full((20, 30), 5, np.uint8)
    flat = np.full((20, 30), 150, np.uint8)
    flat[3, 7] = 255
    with pytest.raises(ImageError, match=r"flat.png: flat frame saturated at 1 pixels.*column 7"):
        flat_field_from_frames(dark, flat, flat_path=tmp_path / "flat.png")
    flat[3, 7] = 5
    with pytest.raises(ImageError, match="not brighter than its dark frame at 1 pixels"):
        flat_field_from_frames(dark, flat, flat_path=tmp_path / "flat.png")
    with pytest.raises(ImageError, match="dark.png: dark frame is 30x20 px"):
        flat_field_from_frames(dark, flat[:, :25], dark_path=tmp_path / "dark.png")
    flat[3, 7] = 150
    correction = flat_field_from_frames(dark, flat)
    with pytest.raises(ImageError, match="c1.png: expected 30x20 px like its camera's flat"):
        correction.correct(np.zeros((20, 31), np.uint8), path=tmp_path / "c1.png")
    write_png(tmp_path / "small.png", dark[:10])
    write_png(tmp_path / "flat.png", flat)
    with pytest.raises(ImageError, match="small.png: expected 30x20 px"):
        read_flat_field(tmp_path / "small.png", tmp_path / "flat.png", size=(30, 20))
