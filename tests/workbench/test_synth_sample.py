"""datasets/sample: readable per FORMATS.md, one of every default case, and regenerable."""

from pathlib import Path

import numpy as np

from recon.io.calib import read_calib
from recon.io.dataset import read_dataset
from recon.io.images import read_image
from recon.io.truth import read_truth, write_truth
from workbench.synth.bond import DEFAULT_MIX, bond_truth, make_bond
from workbench.synth.dataset import bond_generators, choose_case, synth_rig

SAMPLE = Path(__file__).resolve().parents[2] / "datasets" / "sample"
SEED = 2026  # as in datasets/sample/README.md
CASES = ("legal", "t-junction", "legal", "separate", "legal", "triple")


def test_sample_is_a_valid_full_resolution_dataset():
    dataset = read_dataset(SAMPLE / "dataset.json")
    calib = read_calib(dataset.calib)
    assert calib.image_size == (2452, 2056)
    assert calib.frames == ("N", "S", "W")
    cases = []
    for entry in dataset.bonds:
        assert entry.truth is not None
        truth = read_truth(entry.truth)
        cases.append(truth.case)
        assert truth.legal is (truth.case == "legal")
        image = read_image(entry.images["C1"], size=calib.image_size)
        assert image.max() > 100 and np.median(image) < 15
    assert set(DEFAULT_MIX) <= set(cases)
    assert tuple(cases) == CASES
    # The committed part only: the pipeline renders calibration/ beside it, git-ignored.
    committed = [p for p in SAMPLE.rglob("*") if p.is_file() and "calibration" not in p.parts]
    assert sum(p.stat().st_size for p in committed) < 40e6


def test_sample_truth_regenerates_from_its_seed(tmp_path):
    rig = synth_rig(SEED)
    np.testing.assert_array_equal(
        read_calib(SAMPLE / "calib.json").P["C1"]["N"], rig.calibration().P["C1"]["N"]
    )
    for k in (0, 5):
        geometry, _ = bond_generators(SEED, k)
        case = choose_case(geometry, k, CASES)
        path = write_truth(tmp_path / f"{k}.json", bond_truth(make_bond(geometry, rig, case), rig))
        assert path.read_bytes() == (SAMPLE / f"b{k + 1:04d}" / "truth.json").read_bytes()
