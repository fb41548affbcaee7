"""Morphology on hand-built geometry: straight fibres at a known angle and height."""

import numpy as np
import pytest

from recon.preprocess import background_distance
from workbench.study.morphology import bond_morphology, fiber_widths, width_samples_um


def _straight(direction_deg, before_um, after_um, z_um, step_um=5.0):
    d = np.array([np.cos(np.radians(direction_deg)), np.sin(np.radians(direction_deg))])
    s = np.arange(-before_um, after_um + step_um / 2, step_um)
    return np.c_[s[:, None] * d, np.full(len(s), z_um)]


@pytest.mark.parametrize(("angle_deg", "height_um"), [(40.0, 25.0), (75.0, 12.0), (150.0, 30.0)])
def test_two_straight_fibres_give_their_angle_lengths_and_height(angle_deg, height_um):
    a = _straight(10.0, 500.0, 700.0, 0.0)
    b = _straight(10.0 + angle_deg, 400.0, 600.0, height_um)
    m = bond_morphology(a, b, np.array([0.0, 0.0, height_um / 2]))
    assert m.crossing_angle_deg == pytest.approx(min(angle_deg, 180 - angle_deg), abs=1.0)
    assert m.fiber_a_length_um == pytest.approx(1200.0, rel=0.01)
    assert m.fiber_b_length_um == pytest.approx(1000.0, rel=0.01)
    assert m.bond_height_um == pytest.approx(height_um, abs=2.0)
    assert (m.free_length_a1_um, m.free_length_a2_um) == pytest.approx((500.0, 700.0), abs=1.0)
    assert (m.free_length_b1_um, m.free_length_b2_um) == pytest.approx((400.0, 600.0), abs=1.0)
    assert m.fiber_a_curl == pytest.approx(0.0, abs=1e-9)


def test_curl_of_a_half_circle_is_pi_over_two_minus_one():
    t = np.linspace(0.0, np.pi, 400)
    arc = np.c_[300.0 * np.cos(t), 300.0 * np.sin(t), np.zeros_like(t)]
    line = _straight(90.0, 100.0, 500.0, 20.0)
    m = bond_morphology(arc, line, np.array([0.0, 300.0, 10.0]))
    assert m.fiber_a_curl == pytest.approx(np.pi / 2 - 1, rel=1e-3)
    assert m.crossing_angle_deg == pytest.approx(90.0, abs=1.0)
    assert m.bond_height_um == pytest.approx(20.0, abs=1e-6)


def test_widths_of_two_drawn_bands_come_from_the_distance_transform():
    mask = np.zeros((400, 600), np.uint8)
    mask[193:208, 20:581] = 1  # 15 px wide, centred on row 200
    mask[20:381, 296:305] = 1  # 9 px wide, centred on column 300
    a = np.c_[np.arange(20, 581), np.full(561, 200)].astype(float)
    b = np.c_[np.full(361, 300), np.arange(20, 381)].astype(float)
    pixel_um = 2.0
    wa = width_samples_um(
        background_distance(mask > 0), a, b, pixel_size_um=pixel_um, clear_um=50.0
    )
    wb = width_samples_um(
        background_distance(mask > 0), b, a, pixel_size_um=pixel_um, clear_um=50.0
    )
    widths = fiber_widths(wa, wb)
    assert widths.fiber_a_width_um == pytest.approx(15 * pixel_um, rel=0.07)
    assert widths.fiber_b_width_um == pytest.approx(9 * pixel_um, rel=0.07)
    assert widths.fiber_a_width_std_um == pytest.approx(0.0, abs=0.5)
    # samples near the crossing (where the mask is wider) are excluded
    assert wa.max() < 17 * pixel_um
    assert fiber_widths(np.array([]), wb).fiber_a_width_um is None
