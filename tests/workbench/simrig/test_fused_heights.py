"""Heights of re-detected grasp points on the first detection's fibres (hand-checkable)."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.run import fused_heights


def test_each_point_takes_the_height_of_the_nearest_fibre_interpolated_along_it():
    # A fibre rising 1 µm per 10 µm along y, and a level one along x, 600 µm away.
    rising = np.array([[0.0, 0.0, 0.0], [0.0, 100.0, 10.0], [0.0, 200.0, 30.0]])
    level = np.array([[-400.0, 600.0, 5.0], [400.0, 600.0, 5.0]])
    points = np.array(
        [
            [2.0, 50.0, 99.0],  # 2 µm beside the first segment, halfway: z = 5
            [-3.0, 150.0, -7.0],  # halfway along the second segment: z = 20
            [100.0, 604.0, 0.0],  # 4 µm from the level fibre
            [50.0, 300.0, 1.0],  # 100 µm from everything
        ]
    )
    z = fused_heights(points, [rising, level], max_xy_um=10.0)
    assert z[:3] == pytest.approx([5.0, 20.0, 5.0])
    assert np.isnan(z[3])


def test_the_nearer_of_two_fibres_wins_and_the_limit_is_inclusive():
    a = np.array([[0.0, -50.0, 1.0], [0.0, 50.0, 1.0]])
    b = np.array([[6.0, -50.0, 9.0], [6.0, 50.0, 9.0]])
    assert fused_heights(np.array([[2.0, 0.0, 0.0]]), [b, a], max_xy_um=10.0) == [1.0]
    assert fused_heights(np.array([[5.0, 0.0, 0.0]]), [a, b], max_xy_um=10.0) == [9.0]
    assert fused_heights(np.array([[-10.0, 0.0, 0.0]]), [a], max_xy_um=10.0) == [1.0]
    assert np.isnan(fused_heights(np.array([[-10.5, 0.0, 0.0]]), [a], max_xy_um=10.0)[0])
