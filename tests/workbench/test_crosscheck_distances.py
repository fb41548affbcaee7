"""The cross-check's distances (Open3D KD-tree over densely sampled polylines) against the exact
point-to-segment distances."""

import numpy as np
import pytest

from recon.polyline import polyline_distance_um
from workbench.crosscheck import nearest_um, one_sided_um


def test_kd_tree_distances_are_the_exact_ones_within_the_sampling():
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 1.0, 40)[:, None]
    line = np.c_[400 * t, 80 * np.sin(6 * t), 10 * t**2]  # a curved fibre, 400 µm long
    points = rng.uniform([-50, -100, -20], [450, 100, 30], (500, 3))
    exact = polyline_distance_um(points, line)
    fast = nearest_um(points, line)
    assert np.all(fast >= exact - 1e-9)
    assert np.all(fast <= exact + 0.25 + 1e-9)  # samples every 0.5 µm: at most half a step off
    assert nearest_um(line[7], line)[0] <= 0.25  # a vertex lies on the polyline


def test_one_sided_distances_of_two_parallel_lines_are_their_gap():
    a = np.array([[0.0, 0.0, 0.0], [100.0, 0.0, 0.0]])
    b = a + np.array([0.0, 0.0, 3.0])  # 3 µm above
    np.testing.assert_allclose(one_sided_um(a, b), 3.0, atol=1e-9)
    longer = np.array([[-20.0, 0.0, 3.0], [100.0, 0.0, 3.0]])
    d = one_sided_um(longer, a)
    assert d.max() == pytest.approx(np.hypot(20.0, 3.0), abs=1e-6)  # the overhang's far end
