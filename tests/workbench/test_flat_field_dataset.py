"""A dataset with dark and flat frames: detection corrects every image of that camera first."""

import dataclasses

import numpy as np
import pytest

from recon.errors import ImageError
from recon.io.dataset import FlatFieldFrames, read_dataset, write_dataset
from recon.io.images import read_image, write_png
from recon.io.result import read_result
from recon.params import DetectConfig, PreprocessConfig
from workbench.detect_stage import detect_dataset
from workbench.synth.dataset import synth_dataset

PAPER = PreprocessConfig(T=30, background="none", defects_k_sigma=0.0, denoise_um=0.0)


def _optics(shape):
    """A gain falling to 0.45 at the corners, tilted across, and a sloping dark offset."""
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w]
    r2 = ((xx - w / 2) ** 2 + (yy - h / 2) ** 2) / ((w / 2) ** 2 + (h / 2) ** 2)
    return (1.0 - 0.5 * r2) * (0.9 + 0.2 * xx / w), 20.0 + 25.0 * yy / h


@pytest.fixture(scope="module")
def shaded(tmp_path_factory):
    """Two legal half-size bonds seen through uneven optics, with the frames that measure them."""
    out = tmp_path_factory.mktemp("ff") / "ds"
    synth_dataset(out, n=2, seed=2, scale=0.5, cases=("legal",))
    dataset = read_dataset(out / "dataset.json")
    rng = np.random.default_rng(4)
    frames = {}
    for cam in ("C1", "C2"):
        first = read_image(dataset.bonds[0].images[cam])
        gain, dark = _optics(first.shape)
        for entry in dataset.bonds:
            seen = read_image(entry.images[cam]) * gain + dark + rng.normal(0, 0.7, first.shape)
            write_png(entry.images[cam], np.clip(np.rint(seen), 0, 255).astype(np.uint8))
        flat = 200.0 * gain + dark + rng.normal(0, 0.3, first.shape)
        frames[cam] = FlatFieldFrames(
            dark=write_png(out / "ff" / f"{cam}_dark.png", np.rint(dark).astype(np.uint8)),
            flat=write_png(out / "ff" / f"{cam}_flat.png", np.rint(flat).astype(np.uint8)),
        )
    write_dataset(out / "dataset.json", dataclasses.replace(dataset, flat_field=frames))
    return out


def test_flat_field_frames_correct_both_cameras_before_the_paper_threshold(shaded, tmp_path):
    # The dark offset alone is 20-45 DN: T = 30 over it finds no single bond without the frames.
    bare = tmp_path / "bare"
    dataset = read_dataset(shaded / "dataset.json")
    write_dataset(bare / "dataset.json", dataclasses.replace(dataset, flat_field=None))
    got = detect_dataset(
        bare / "dataset.json", tmp_path / "r0", config=DetectConfig(), preprocess=PAPER
    )
    assert got.legal == 0
    got = detect_dataset(
        shaded / "dataset.json", tmp_path / "r1", config=DetectConfig(), preprocess=PAPER
    )
    assert got.legal == 2 and not got.errors
    result = read_result(tmp_path / "r1" / "b0001.json")
    assert result.params["flat_field"] == ["C1", "C2"]
    assert result.params["threshold_start_dn"] == {"C1": 30, "C2": 30}
    assert result.params["defects_replaced"] == {"C1": 0, "C2": 0}


def test_a_saturated_flat_stops_the_run_before_anything_is_written(shaded, tmp_path):
    dataset = read_dataset(shaded / "dataset.json")
    flat = read_image(dataset.flat_field["C2"].flat)
    flat[10, 12] = 255
    bad = tmp_path / "C2_flat.png"
    write_png(bad, flat)
    frames = {**dataset.flat_field, "C2": FlatFieldFrames(dataset.flat_field["C2"].dark, bad)}
    write_dataset(shaded / "bad.json", dataclasses.replace(dataset, flat_field=frames))
    out = tmp_path / "results"
    with pytest.raises(ImageError, match=r"C2_flat.png: flat frame saturated at 1 pixels"):
        detect_dataset(shaded / "bad.json", out, config=DetectConfig(), preprocess=PAPER)
    assert not out.exists()
