"""The per-image entry point on drawn bonds with known strokes and cases."""

import numpy as np
import pytest
from scipy.spatial import KDTree

from recon.analyse import ImageAnalysis, analyse_image
from recon.errors import FormatError, ImageError, InputError
from recon.io.config import config_from_mapping
from recon.params import PreprocessConfig
from tests.recon._images import FULL_PIXEL_UM, BondImage, make_case

EXPECTED = {
    "cross": None,
    "t-junction": "end-points",
    "separate": "several-objects",
    "triple": "end-points",
    "border": "out-of-view",
}


def _analyse(case: str, seed: int, **overrides) -> tuple[ImageAnalysis, BondImage]:
    drawn = make_case(case, np.random.default_rng(seed), scale=0.5)
    config = PreprocessConfig(**overrides)
    return analyse_image(drawn.image, config, pixel_size_um=drawn.pixel_size_um), drawn


@pytest.mark.parametrize("variant", ["paper", "ignore-small"])
@pytest.mark.parametrize("case", sorted(EXPECTED))
def test_each_case_gets_its_reason(case, variant):
    for seed in (11, 12):
        analysis, _ = _analyse(case, seed, variant=variant)
        assert analysis.reason == EXPECTED[case], (case, seed)
        assert (analysis.bond is not None) == (EXPECTED[case] is None)


PAPER = {"T": 30, "background": "none", "defects_k_sigma": 0.0, "denoise_um": 0.0}


@pytest.mark.parametrize(("seed", "mode"), [(3, PAPER), (11, {})])
def test_legal_bond_fibres_follow_the_drawn_strokes(seed, mode):
    analysis, drawn = _analyse("cross", seed, **mode)
    bond = analysis.bond
    assert bond is not None and analysis.graph is not None
    trees = [KDTree(s) for s in drawn.strokes_px]
    # F and F' are each one stroke: every pixel within a couple of px of the same stroke.
    assigned = set()
    for fibre in bond.fibers_px:
        dist = np.array([t.query(fibre)[0] for t in trees])
        best = int(np.argmin(np.median(dist, axis=1)))
        assigned.add(best)
        assert np.percentile(dist[best], 95) < 2.5
        # Ordered end to end: consecutive pixels are neighbours (a cluster may skip a pixel).
        steps = np.linalg.norm(np.diff(fibre, axis=0), axis=1)
        assert steps.max() <= 3.0
        # It covers the stroke: both stroke ends lie near the fibre's ends.
        stroke = drawn.strokes_px[best]
        ends = np.sort([np.linalg.norm(fibre[[0, -1]] - stroke[k], axis=1).min() for k in (0, -1)])
        assert ends[-1] < 0.5 * drawn.widths_px[best] + 4
    assert assigned == {0, 1}
    assert analysis.low_dn == mode.get("T", analysis.low_dn)
    assert analysis.stable_levels == analysis.threshold_dn - analysis.low_dn + 1
    assert analysis.binary.dtype == bool and analysis.skeleton.dtype == bool
    assert set(analysis.timings_s) >= {"threshold", "clean", "thin", "graph", "sort", "total"}


def test_threshold_margin_backs_off_inside_the_stable_range():
    plain, _ = _analyse("cross", 4)
    backed, _ = _analyse("cross", 4, margin_dn=5)
    assert backed.threshold_dn == max(plain.low_dn, plain.threshold_dn - 5)
    assert backed.stable_levels == plain.stable_levels
    # A lower threshold keeps a superset of the pixels (before smoothing they nest exactly).
    assert backed.binary.sum() >= plain.binary.sum()


def test_literal_and_fast_methods_give_the_same_analysis():
    fast, _ = _analyse("cross", 5)
    literal, _ = _analyse("cross", 5, method="literal")
    assert fast.threshold_dn == literal.threshold_dn
    np.testing.assert_array_equal(fast.binary, literal.binary)
    assert fast.bond is not None and literal.bond is not None
    for a, b in zip(fast.bond.fibers_px, literal.bond.fibers_px, strict=True):
        np.testing.assert_array_equal(a, b)


def test_dark_image_has_no_object():
    rng = np.random.default_rng(0)
    image = np.clip(rng.normal(12, 3, (300, 400)), 0, 255).astype(np.uint8)
    analysis = analyse_image(image, PreprocessConfig(), pixel_size_um=FULL_PIXEL_UM)
    assert analysis.reason == "no-object"
    assert analysis.graph is None and analysis.bond is None and not analysis.skeleton.any()


def test_bad_inputs_raise_input_errors():
    with pytest.raises(ImageError, match="2D uint8"):
        analyse_image(np.zeros((10, 10, 3), np.uint8), PreprocessConfig(), pixel_size_um=2.0)
    with pytest.raises(ImageError, match="2D uint8"):
        analyse_image(np.zeros((10, 10), np.float32), PreprocessConfig(), pixel_size_um=2.0)
    with pytest.raises(InputError, match="pixel size"):
        analyse_image(np.zeros((10, 10), np.uint8), PreprocessConfig(), pixel_size_um=0.0)


def test_config_refuses_misspelt_keys_and_bad_variants():
    with pytest.raises(FormatError, match="unknown key"):
        config_from_mapping(PreprocessConfig, {"D": 100}, source=None)
    with pytest.raises(FormatError, match="variant"):
        config_from_mapping(PreprocessConfig, {"variant": "paperish"}, source=None)
    config = config_from_mapping(PreprocessConfig, {"T": 25, "W_um": 40}, source=None)
    assert config.T == 25 and config.W_um == 40.0


@pytest.fixture(scope="module")
def synthetic_bonds():
    """Bonds from the workbench's renderer at half scale, with their truth in pixels of C1."""
    from recon.camera import project
    from workbench.synth.bond import bond_truth, make_bond
    from workbench.synth.render import render_pair
    from workbench.synth.rig import random_rig

    rig = random_rig(np.random.default_rng(31), scale=0.5)
    pixel_um = rig.calibration().pixel_size_um()
    out = []
    for k, case in enumerate(["legal", "legal", "legal", "t-junction", "separate", "triple"]):
        rng = np.random.default_rng(1000 + k)
        bond = make_bond(rng, rig, case)
        image, _ = render_pair(bond, rig, rng)
        truth = bond_truth(bond, rig)
        P = rig.P("C1", truth.frame)
        fibres = [project(P, f.centerline_um) for f in truth.fibers.values()]
        out.append((case, image, pixel_um, truth.legal, fibres))
    return out


def test_rendered_bonds_get_the_truth_legality_and_fibres(synthetic_bonds):
    config = PreprocessConfig()
    for case, image, pixel_um, legal, fibres in synthetic_bonds:
        analysis = analyse_image(image, config, pixel_size_um=pixel_um)
        assert (analysis.reason is None) == legal, case
        if analysis.bond is None:
            continue
        trees = [KDTree(f) for f in fibres[:2]]
        for fibre in analysis.bond.fibers_px:
            dist = min((t.query(fibre)[0] for t in trees), key=np.median)
            assert np.median(dist) < 1.0 and np.percentile(dist, 95) < 2.5, case
