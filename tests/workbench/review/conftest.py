"""Rendered bonds shared by the review tests: detected once, reviewed once."""

import pytest

from workbench.cli import main
from workbench.review.run import ReviewConfig, review_results
from workbench.synth.dataset import synth_dataset

SIZE = (400, 300)
FRAMES = 5


@pytest.fixture(scope="session")
def results(tmp_path_factory):
    """Two half-size bonds (a graspable legal one and a T-junction), detected and planned."""
    root = tmp_path_factory.mktemp("review")
    dataset = root / "ds"
    synth_dataset(dataset, n=2, seed=0, scale=0.5, cases=("legal", "t-junction"))
    # The paper's literal plan: the legal bond's plan lies within the default "auto" margin.
    literal = root / "literal.toml"
    literal.write_text('[grasp]\nmargin = "fixed"\nmargin_um = 0.0\n', encoding="utf-8")
    out = str(root / "detect")
    assert main(["detect", "--dataset", str(dataset), "--out", out, "--config", str(literal)]) == 0
    return dataset, root / "detect"


@pytest.fixture(scope="session")
def reviewed(results, tmp_path_factory):
    _, detect = results
    out = tmp_path_factory.mktemp("sheet")
    config = ReviewConfig(width_px=SIZE[0], gif_frames=FRAMES, overlay_px=600)
    index = review_results(detect, out, config=config, workers=1)
    return out, index
