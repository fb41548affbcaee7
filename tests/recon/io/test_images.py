"""recon.io.images: 8-bit greyscale PNG/TIFF round trip and one clear ImageError per fault."""

import os

import cv2
import numpy as np
import pytest
from PIL import Image

from recon.errors import ImageError
from recon.io.images import read_image, write_png
from tests.recon.io._png import huge_png


@pytest.fixture()
def image():
    return np.random.default_rng(3).integers(0, 256, size=(48, 64), dtype=np.uint8)


def test_png_round_trip_is_exact_and_repeatable(tmp_path, image):
    a = write_png(tmp_path / "a.png", image)
    b = write_png(tmp_path / "sub" / "b.png", image)
    np.testing.assert_array_equal(read_image(a, size=(64, 48)), image)
    assert a.read_bytes() == b.read_bytes()
    assert not list(tmp_path.glob(".*.tmp"))
    mask = os.umask(0)
    os.umask(mask)
    assert a.stat().st_mode & 0o777 == 0o666 & ~mask


def test_reads_8_bit_tiff(tmp_path, image):
    path = tmp_path / "a.tif"
    assert cv2.imwrite(str(path), image)
    np.testing.assert_array_equal(read_image(path), image)


def test_missing_file(tmp_path):
    with pytest.raises(ImageError, match="does not exist") as info:
        read_image(tmp_path / "nope.png")
    assert info.value.path == tmp_path / "nope.png"


@pytest.mark.parametrize("suffix", [".png", ".tif"])
def test_truncated_file(tmp_path, image, suffix):
    full = tmp_path / f"full{suffix}"
    assert cv2.imwrite(str(full), image)
    cut = tmp_path / f"cut{suffix}"
    cut.write_bytes(full.read_bytes()[: full.stat().st_size // 2])
    with pytest.raises(ImageError, match="truncated|readable") as info:
        read_image(cut)
    assert info.value.path == cut


def test_not_an_image(tmp_path):
    path = tmp_path / "x.png"
    path.write_text("hello")
    with pytest.raises(ImageError, match="not a readable PNG or TIFF"):
        read_image(path)


def test_colour_image(tmp_path, image):
    path = tmp_path / "rgb.png"
    Image.fromarray(np.dstack([image] * 3)).save(path)
    with pytest.raises(ImageError, match="greyscale.*'RGB'"):
        read_image(path)


def test_16_bit_image(tmp_path, image):
    path = tmp_path / "deep.png"
    assert cv2.imwrite(str(path), image.astype(np.uint16) * 256)
    with pytest.raises(ImageError, match="8-bit greyscale"):
        read_image(path)


def test_other_format(tmp_path, image):
    path = tmp_path / "a.bmp"
    Image.fromarray(image).save(path)
    with pytest.raises(ImageError, match="PNG or TIFF image, got BMP"):
        read_image(path)


def test_wrong_size(tmp_path, image):
    path = write_png(tmp_path / "a.png", image)
    with pytest.raises(ImageError, match="expected 2452x2056 px.*got 64x48"):
        read_image(path, size=(2452, 2056))


def test_write_refuses_non_uint8(tmp_path):
    with pytest.raises(ValueError, match="uint8"):
        write_png(tmp_path / "a.png", np.zeros((4, 4), np.float32))
    assert not (tmp_path / "a.png").exists()


@pytest.mark.parametrize("side", [20000, 10000])  # beyond Pillow's error, and its warning, limit
def test_a_decompression_bomb_is_an_image_error(tmp_path, side):
    path = huge_png(tmp_path / "bomb.png", side, side)
    with pytest.raises(ImageError, match=f"bomb.png: too large to decode safely.*{side * side}"):
        read_image(path)
    with pytest.raises(ImageError, match="too large to decode safely.*expected 2452x2056 px"):
        read_image(path, size=(2452, 2056))


def test_a_wrong_size_is_refused_from_the_header(tmp_path):
    # 6000 x 6000 is below Pillow's limits: the header alone shows it is not the camera's.
    path = huge_png(tmp_path / "big.png", 6000, 6000, bits=8)
    with pytest.raises(ImageError, match="expected 2452x2056 px.*got 6000x6000"):
        read_image(path, size=(2452, 2056))


def test_a_corrupt_byte_in_the_pixel_data_is_an_image_error(tmp_path, image):
    # The header still reads (size, mode); the damaged stream fails its checksum on decoding.
    path = write_png(tmp_path / "a.png", image)
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(ImageError, match="a.png: unreadable or truncated.*expected 64x48 px"):
        read_image(path, size=(64, 48))
