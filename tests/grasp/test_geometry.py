"""Grasp geometry: chords of grasp sections, acute line angles, KD-tree distances."""

import numpy as np
import pytest

from grasp.geometry import (
    chord_angle_rad,
    clear_of_polyline,
    line_angle_between_rad,
    nearest_distance_um,
)
from recon.polyline import arc_length_um


def _arc(radius_um: float, count: int) -> np.ndarray:
    t = np.linspace(0, np.pi / 2, count)
    return np.c_[radius_um * np.cos(t), radius_um * np.sin(t), np.zeros(count)]


def test_chord_of_a_straight_fibre_is_its_direction_and_is_cut_short_at_the_ends():
    angle = np.deg2rad(120.0)
    s = np.linspace(0, 1000, 101)
    line = np.c_[s * np.cos(angle), s * np.sin(angle), np.linspace(0, 50, 101)]
    got = chord_angle_rad(line, arc_length_um(line), np.array([0.0, 500.0, 1000.0]), 200.0)
    np.testing.assert_allclose(got, angle, atol=1e-12)


def test_chord_of_an_arc_is_perpendicular_to_the_radius_at_the_section_centre():
    arc = _arc(1000.0, 2000)
    s = arc_length_um(arc)
    at = np.array([s[-1] / 2])
    # Centre of the quarter circle at 45 degrees: the chord there runs at 135 degrees.
    np.testing.assert_allclose(chord_angle_rad(arc, s, at, 200.0), np.deg2rad(135.0), atol=1e-6)
    # Near an end the section is cut short: the chord runs from the end to 100 µm past it.
    near_end = chord_angle_rad(arc, s, np.array([0.0]), 200.0)[0]
    expected = np.pi / 2 + 0.5 * (100.0 / 1000.0)  # chord angle of an arc of 0.1 rad from 0
    assert near_end == pytest.approx(expected, abs=1e-5)


def test_vertical_section_has_no_direction():
    line = np.c_[np.zeros(11), np.zeros(11), np.linspace(0, 500, 11)]
    assert np.isnan(chord_angle_rad(line, arc_length_um(line), np.array([250.0]), 200.0)[0])


def test_line_angle_between_is_acute_and_undirected():
    a = np.deg2rad([10.0, 10.0, 170.0, 0.0])
    b = np.deg2rad([100.0, 190.0, 10.0, 90.0])
    np.testing.assert_allclose(np.rad2deg(line_angle_between_rad(a, b)), [90, 0, 20, 90], atol=1e-9)


def test_kd_tree_distance_matches_brute_force():
    rng = np.random.default_rng(3)
    vertices = rng.uniform(0, 1000, (500, 3))
    query = rng.uniform(0, 1000, (300, 3))
    expected = np.linalg.norm(query[:, None] - vertices[None], axis=2).min(axis=1)
    np.testing.assert_allclose(nearest_distance_um(query, vertices), expected, rtol=1e-12)


def test_kd_tree_distance_matches_open3d_nearest_neighbour_search():
    import open3d as o3d

    rng = np.random.default_rng(4)
    vertices = rng.uniform(0, 1000, (400, 3))
    query = rng.uniform(-100, 1100, (250, 3))
    nns = o3d.core.nns.NearestNeighborSearch(o3d.core.Tensor.from_numpy(vertices))
    nns.knn_index()
    _, d2 = nns.knn_search(o3d.core.Tensor.from_numpy(query), 1)
    np.testing.assert_allclose(nearest_distance_um(query, vertices), np.sqrt(d2.numpy()[:, 0]),
                               rtol=1e-9)  # fmt: skip


def _segment_distances(points, polyline):
    a, b = polyline[:-1], polyline[1:]
    ab = b - a
    t = np.clip(np.einsum("psd,sd->ps", points[:, None] - a[None], ab) / (ab * ab).sum(1), 0, 1)
    nearest = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(points[:, None] - nearest, axis=2).min(axis=1)


@pytest.mark.parametrize("seed", [5, 6, 7])
def test_clear_of_polyline_answers_as_the_exact_segment_distance(seed):
    rng = np.random.default_rng(seed)
    # A wiggly fibre resampled at 1 µm, and a coarse crooked polyline passing near it.
    s = np.linspace(0, 2400, 2401)
    fibre = np.c_[s, 300 * np.sin(s / 400), 20 * np.cos(s / 150)]
    other = np.c_[rng.uniform(-200, 2600, 9), rng.uniform(-500, 500, 9), rng.uniform(0, 40, 9)]
    other = other[np.argsort(other[:, 0])]
    exact = _segment_distances(fibre, other)
    # Thresholds per point, many of them within a fraction of a µm of the exact distance.
    need = np.where(rng.random(len(s)) < 0.5, exact + rng.uniform(-0.6, 0.6, len(s)),
                    rng.uniform(0, 600, len(s)))  # fmt: skip
    got = clear_of_polyline(fibre, other, need, spacing_um=1.0)
    np.testing.assert_array_equal(got, exact >= need)
    assert 0.2 < got.mean() < 0.8
