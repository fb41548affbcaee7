"""Thinning, neighbour counts, the skeleton graph, spur pruning and path lengths."""

import cv2
import numpy as np
import pytest

from recon.skeleton import neighbour_counts, path_length_px, skeleton_graph, thin
from tests.recon._images import curve, skeleton_from_polylines


def _line_pixels(start, end) -> np.ndarray:
    canvas = skeleton_from_polylines([np.array([start, end], float)], (300, 300))
    # Order the pixels of the line from start to end (a digital straight line is monotone).
    vv, uu = np.nonzero(canvas)
    d = np.array(end, float) - np.array(start, float)
    pts = np.c_[uu, vv].astype(float)
    return pts[np.argsort(pts @ d)]


@pytest.mark.parametrize("angle_deg", [0, 10, 22.5, 30, 45, 60, 67.5, 80])
def test_path_length_has_no_staircase_inflation(angle_deg):
    a = np.deg2rad(angle_deg)
    start = np.array([20.0, 20.0])
    end = np.round(start + 200 * np.array([np.cos(a), np.sin(a)]))
    path = _line_pixels(start, end)
    true = float(np.linalg.norm(end - start))
    naive = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
    assert path_length_px(path) == pytest.approx(true, rel=0.005)
    if angle_deg in (22.5, 67.5):
        assert naive > 1.07 * true  # what the pixel-step sum would report


def test_path_length_of_a_circular_arc():
    r, sweep = 80.0, np.pi / 2
    t = np.linspace(0, sweep, 400)
    arc = np.c_[100 + r * np.cos(t), 100 + r * np.sin(t)]
    path = _trace(skeleton_from_polylines([arc], (200, 200)), np.round(arc[0]))
    assert path_length_px(path) == pytest.approx(r * sweep, rel=0.01)


def _trace(skeleton: np.ndarray, start) -> np.ndarray:
    graph = skeleton_graph(skeleton, spur_px=3)
    (path,) = graph.paths_px
    return path if np.allclose(path[0], start) else path[::-1]


def test_neighbour_counts_find_ends_and_branch_points():
    skel = np.zeros((7, 7), bool)
    skel[3, 1:6] = True
    skel[1:3, 3] = True
    nb = neighbour_counts(skel)
    assert nb[3, 1] == 1 and nb[3, 5] == 1 and nb[1, 3] == 1
    assert nb[3, 3] == 3  # the T's branch point
    assert nb[3, 2] == 3 and nb[3, 4] == 3  # 8-neighbours of the stem pixel too: one cluster
    assert nb[0, 0] == 0


def test_plus_sign_graph():
    c = np.array([50.0, 50.0])
    tips = c + np.array([[30, 0], [0, 20], [-25, 0], [0, -35]])
    skel = skeleton_from_polylines([np.array([c, t]) for t in tips], (101, 101))
    graph = skeleton_graph(skel, spur_px=5)
    assert len(graph.end_nodes) == 4 and len(graph.branch_nodes) == 1
    (j,) = graph.branch_nodes
    np.testing.assert_array_equal(graph.nodes_px[j], c)
    assert graph.degrees[j] == 4
    np.testing.assert_allclose(np.sort(graph.lengths_px), [20, 25, 30, 35], atol=0.2)
    np.testing.assert_array_equal(graph.to_mask(skel.shape), skel)


def test_spurs_are_pruned_and_long_branches_kept():
    line = np.array([[10.0, 50.0], [150.0, 50.0]])
    spur = np.array([[60.0, 50.0], [60.0, 46.0]])  # 4 px
    branch = np.array([[100.0, 50.0], [100.0, 80.0]])  # 30 px
    skel = skeleton_from_polylines([line, spur, branch], (120, 160))
    graph = skeleton_graph(skel, spur_px=8)
    assert len(graph.end_nodes) == 3 and len(graph.branch_nodes) == 1
    # The branch point may move a pixel along the stem when its pixel is redundant.
    np.testing.assert_allclose(graph.nodes_px[graph.branch_nodes[0]], [100, 50], atol=1)
    assert not graph.to_mask(skel.shape)[46:49, 60].any()
    np.testing.assert_allclose(np.sort(graph.lengths_px), [30, 50, 90], atol=1.2)


def test_fork_at_a_blunt_end_keeps_the_longer_prong():
    line = np.array([[10.0, 50.0], [100.0, 50.0]])
    short = np.array([[100.0, 50.0], [103.0, 47.0]])
    long = np.array([[100.0, 50.0], [105.0, 55.0]])
    graph = skeleton_graph(skeleton_from_polylines([line, short, long], (100, 120)), spur_px=10)
    assert len(graph.edges) == 1 and len(graph.branch_nodes) == 0
    ends = {tuple(p) for p in graph.nodes_px[graph.end_nodes]}
    assert ends == {(10.0, 50.0), (105.0, 55.0)}


def test_staircase_corner_is_not_a_branch_point():
    # A 4-connected step (an L corner) in a line gives pixels with three neighbours.
    skel = np.zeros((20, 40), bool)
    skel[10, 2:20] = True
    skel[9, 19:38] = True  # 10,19 and 9,19 make a corner: (10,18),(9,19),(10,19) a triangle
    nb = neighbour_counts(skel)
    assert nb.max() >= 3
    graph = skeleton_graph(skel, spur_px=3)
    assert len(graph.edges) == 1 and len(graph.branch_nodes) == 0
    assert len(graph.end_nodes) == 2


def test_thin_gives_a_one_pixel_centreline_of_a_thick_stroke():
    stroke = curve(np.array([20.0, 30.0]), np.array([280.0, 170.0]), 40.0)
    mask = np.zeros((200, 300), np.uint8)
    cv2.polylines(mask, [np.round(stroke).astype(np.int32)], False, 1, 11)
    for method in ("zhang", "lee"):
        skel = thin(mask.astype(bool), method=method)
        # One pixel wide: no 2x2 block is fully on.
        blocks = skel[:-1, :-1] & skel[1:, :-1] & skel[:-1, 1:] & skel[1:, 1:]
        assert not blocks.any()
        graph = skeleton_graph(skel, spur_px=8)
        assert len(graph.edges) == 1 and len(graph.end_nodes) == 2
        vv, uu = np.nonzero(skel)
        dist = np.min(np.linalg.norm(stroke[None] - np.c_[uu, vv][:, None], axis=2), axis=1)
        assert np.percentile(dist, 95) < 1.0
        # Thinning shortens each end by about half the stroke width.
        true_length = float(np.sum(np.linalg.norm(np.diff(stroke, axis=0), axis=1)))
        assert true_length - 12 < graph.lengths_px[0] < true_length + 1


def _thinning_cases() -> list[np.ndarray]:
    """Masks for the thinning comparison: blobs, strokes, 1-px features, borders, corners."""
    rng = np.random.default_rng(14)
    cases = []
    for k in range(60):
        shape = (int(rng.integers(3, 70)), int(rng.integers(3, 70)))
        noise = rng.random(shape) < rng.uniform(0.05, 0.95)
        if k % 3 == 0:  # smooth blobs, touching the border
            smooth = cv2.GaussianBlur(noise.astype(np.float32), (0, 0), rng.uniform(0.5, 3.0))
            noise = smooth > rng.uniform(0.2, 0.6)
        cases.append(noise)
    for seed in range(8):  # thick and 1-px strokes crossing each other and the border
        stroke_rng = np.random.default_rng(seed)
        mask = np.zeros((90, 110), np.uint8)
        for _ in range(3):
            a, b = stroke_rng.uniform(-0.1, 1.1, (2, 2)) * (110, 90)
            line = curve(a, b, stroke_rng.uniform(-30, 30))
            width = int(stroke_rng.integers(1, 14))
            cv2.polylines(mask, [np.round(line).astype(np.int32)], False, 1, width)
        cases.append(mask > 0)
    full = np.ones((7, 9), bool)  # the whole image on
    single = np.zeros((5, 5), bool)  # one pixel, and one in a corner
    single[2, 2] = single[0, 4] = True
    staircase = np.zeros((10, 10), bool)  # a 4-connected staircase (the table's departures)
    for i in range(8):
        staircase[i + 1, i + 1] = staircase[i + 1, i + 2] = True
    cases += [full, single, staircase, np.ones((1, 6), bool), np.ones((6, 1), bool)]
    return cases


def test_compiled_thinning_equals_scikit_image_pixel_for_pixel(synthetic_masks):
    from skimage.morphology import skeletonize

    for mask in [*_thinning_cases(), *synthetic_masks]:
        np.testing.assert_array_equal(thin(mask), skeletonize(mask))


def test_compiled_thinning_leaves_the_input_alone_and_an_empty_mask_empty():
    mask = np.zeros((40, 50), bool)
    assert not thin(mask).any()
    mask[10:20, 5:45] = True
    before = mask.copy()
    skel = thin(mask)
    np.testing.assert_array_equal(mask, before)
    # A 10 x 40 bar thins to a horizontal line on its middle rows, shortened at both ends.
    rows, cols = np.nonzero(skel)
    assert set(rows) <= {14, 15} and cols.min() >= 5 + 3 and cols.max() <= 44 - 3


@pytest.fixture(scope="module")
def synthetic_masks() -> list[np.ndarray]:
    """Cleaned masks of bonds from the workbench's renderer (half scale), as detect makes them."""
    from recon.analyse import analyse_image
    from recon.params import PreprocessConfig
    from workbench.synth.bond import make_bond
    from workbench.synth.render import render_pair
    from workbench.synth.rig import random_rig

    rig = random_rig(np.random.default_rng(41), scale=0.5)
    pixel_um = rig.calibration().pixel_size_um()
    masks = []
    for k, case in enumerate(["legal", "legal", "t-junction", "triple"]):
        rng = np.random.default_rng(2000 + k)
        for image in render_pair(make_bond(rng, rig, case), rig, rng):
            analysis = analyse_image(image, PreprocessConfig(), pixel_size_um=pixel_um)
            if analysis.binary.any():
                masks.append(analysis.binary)
    assert len(masks) >= 6
    return masks


def _assert_same_graph(got, want):
    np.testing.assert_array_equal(got.nodes_px, want.nodes_px)
    np.testing.assert_array_equal(got.edges, want.edges)
    assert len(got.paths_px) == len(want.paths_px)
    for a, b in zip(got.paths_px, want.paths_px, strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(got.lengths_px, want.lengths_px)


def _random_skeleton(seed: int, shape=(120, 150)) -> np.ndarray:
    """Thick random strokes and blobs thinned: crossings, clusters, loops, spurs, border hits."""
    rng = np.random.default_rng(seed)
    mask = np.zeros(shape, np.uint8)
    for _ in range(rng.integers(1, 6)):
        a, b = rng.uniform(-10, 1, 2) * shape[::-1], rng.uniform(0, 1.1, 2) * shape[::-1]
        stroke = curve(a, b, rng.uniform(-40, 40))
        cv2.polylines(mask, [np.round(stroke).astype(np.int32)], False, 1, int(rng.integers(1, 9)))
    noise = rng.random(shape) < rng.uniform(0.0, 0.08)
    return thin((mask > 0) | noise, method="zhang" if seed % 2 else "lee")


@pytest.mark.parametrize("seed", range(16))
def test_compiled_graph_equals_the_python_reference(seed):
    skel = _random_skeleton(seed)
    assert skel.any()
    for spur_px in (0.0, 5.0, 40.0):
        compiled = skeleton_graph(skel, spur_px=spur_px, method="compiled")
        _assert_same_graph(compiled, skeleton_graph(skel, spur_px=spur_px, method="python"))


def test_compiled_graph_of_small_cases_equals_the_reference():
    cases = []
    ring = np.zeros((12, 12), bool)  # a closed loop without nodes, and an isolated pixel
    ring[2, 3:8] = ring[8, 3:8] = ring[3:8, 2] = ring[3:8, 8] = True
    ring[10, 10] = True
    cases.append(ring)
    tailed = ring.copy()  # a loop with a tail touching the image border
    tailed[5, 9:12] = True
    cases.append(tailed)
    corner = np.zeros((5, 5), bool)  # pixels in the image corners only
    corner[0, 0] = corner[4, 4] = corner[0, 1] = True
    cases.append(corner)
    cases.append(np.zeros((4, 4), bool))
    for skel in cases:
        want = skeleton_graph(skel, spur_px=3, method="python")
        _assert_same_graph(skeleton_graph(skel, spur_px=3, method="compiled"), want)
