"""Projection (Eq. 1) and triangulation (Eq. 4) against an exact synthetic rig."""

import numpy as np
import pytest

from recon.camera import pixel_size_um, project, triangulate
from workbench.synth.rig import FIELD_OF_VIEW_UM, FULL_SIZE_PX, random_rig


@pytest.fixture(scope="module")
def rig():
    return random_rig(np.random.default_rng(7))


def test_project_hand_checkable_matrix():
    # Orthographic-like camera: u = x / 2 + 10, v = y / 2 + 20 with w = 1.
    P = np.array([[0.5, 0, 0, 10], [0, 0.5, 0, 20], [0, 0, 0, 1.0]])
    m = project(P, np.array([[0.0, 0, 0], [4, 6, 99]]))
    np.testing.assert_allclose(m, [[10, 20], [12, 23]])


def test_triangulate_recovers_points_exactly_from_exact_pixels(rig):
    rng = np.random.default_rng(1)
    stage = np.c_[rng.uniform(-2500, 2500, (200, 2)), rng.uniform(0, 60, 200)]
    for frame in ("N", "S", "W"):
        points = rig.to_frame(frame, stage)
        P1, P2 = rig.P("C1", frame), rig.P("C2", frame)
        got = triangulate(P1, P2, project(P1, points), project(P2, points))
        np.testing.assert_allclose(got, points, atol=1e-6)


def test_triangulation_error_is_within_the_stereo_geometry(rig):
    # Half a pixel of noise: xy stays near a pixel size, z is ~1/(baseline angle) noisier.
    rng = np.random.default_rng(2)
    points = rig.to_frame("N", np.c_[rng.uniform(-2000, 2000, (500, 2)), np.zeros(500)])
    P1, P2 = rig.P("C1", "N"), rig.P("C2", "N")
    m1 = project(P1, points) + rng.normal(0, 0.5, (500, 2))
    m2 = project(P2, points) + rng.normal(0, 0.5, (500, 2))
    err = np.linalg.norm(triangulate(P1, P2, m1, m2) - points, axis=1)
    pixel_um = FIELD_OF_VIEW_UM / FULL_SIZE_PX[0]
    assert np.median(err) < 12 * pixel_um
    reprojected = project(P1, triangulate(P1, P2, m1, m2))
    assert np.median(np.linalg.norm(reprojected - m1, axis=1)) < 0.5


def test_triangulate_refuses_mismatched_shapes(rig):
    P = rig.P("C1", "N")
    with pytest.raises(ValueError, match="differ in shape"):
        triangulate(P, P, np.zeros((3, 2)), np.zeros((2, 2)))


def test_pixel_size_on_the_sample_plane(rig):
    size = pixel_size_um(rig.P_stage["C1"], np.zeros(3))
    assert size == pytest.approx(FIELD_OF_VIEW_UM / FULL_SIZE_PX[0], rel=0.05)
    # Seen 10 degrees off the plane's normal the footprint grows by 1 / cos.
    tilted = pixel_size_um(rig.P_stage["C1"], np.zeros(3), np.array([np.sin(0.1745), 0, 1]))
    assert tilted > size
