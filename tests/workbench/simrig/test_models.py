"""Contact model and pull analysis on hand-checkable geometry and curves."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.simrig.contact import ContactParams, close_jaws
from workbench.simrig.force import BondMechanics, ForceChannel, analyse_pull
from workbench.simrig.session import bond_seed

PARAMS = ContactParams()


def _line(start, end, n=200):
    return np.linspace(start, end, n)


def test_a_fibre_across_the_jaws_is_held_and_one_beside_them_is_not():
    along_y = _line((5.0, -500.0, 0.0), (5.0, 500.0, 0.0))  # 5 µm off-centre, along N's axis
    far = _line((300.0, -500.0, 0.0), (300.0, 500.0, 0.0))
    grip = close_jaws("N", np.zeros(3), {"A": along_y, "B": far}, PARAMS)
    assert grip.held == "A" and grip.pinched == ()
    assert grip.offcentre_um == pytest.approx(5.0)
    assert grip.misalign_deg == pytest.approx(0.0, abs=1e-6)
    expected = PARAMS.slip_p0 + PARAMS.slip_offcentre * (5.0 / PARAMS.max_offcentre_um) ** 2
    assert grip.slip_probability == pytest.approx(expected)


def test_misaligned_high_or_open_jaws_hold_nothing_and_a_second_fibre_is_pinched():
    turned = _line((-500.0, -500.0, 0.0), (500.0, 500.0, 0.0))  # 45 degrees off the axis
    assert close_jaws("N", np.zeros(3), {"A": turned}, PARAMS).held is None
    high = _line((0.0, -500.0, 40.0), (0.0, 500.0, 40.0))  # above the 60 µm jaw height
    assert close_jaws("N", np.zeros(3), {"A": high}, PARAMS).held is None
    on = _line((0.0, -500.0, 0.0), (0.0, 500.0, 0.0))
    assert close_jaws("N", np.zeros(3), {"A": on}, PARAMS, closed=False).held is None
    cross = _line((-20.0, -500.0, 0.0), (-20.0, 500.0, 0.0))
    grip = close_jaws("N", np.zeros(3), {"A": on, "B": cross}, PARAMS)
    assert (grip.held, grip.pinched) == ("A", ("B",))
    # The west jaws take fibres along x.
    assert close_jaws("W", np.zeros(3), {"A": on}, PARAMS).held is None
    along_x = _line((-500.0, 0.0, 0.0), (500.0, 0.0, 0.0))
    assert close_jaws("W", np.zeros(3), {"B": along_x}, PARAMS).held == "B"


def test_at_the_jaw_tolerance_misalignment_doubles_the_slip_chance_of_a_perfect_grip():
    tolerance = PARAMS.jaw_tolerance_deg()
    assert tolerance == pytest.approx(35.0 * np.sqrt(0.01 / 0.15))  # 9.04 degrees
    a = np.deg2rad(tolerance)
    end = 500.0 * np.array([np.sin(a), np.cos(a), 0.0])
    tilted = _line(-end, end, n=201)  # a vertex at the jaw centre: not off-centre at all
    grip = close_jaws("S", np.zeros(3), {"A": tilted}, PARAMS)
    assert grip.held == "A" and grip.misalign_deg == pytest.approx(tolerance, abs=1e-6)
    assert grip.slip_probability == pytest.approx(2 * PARAMS.slip_p0, rel=1e-9)
    assert ContactParams(slip_misalign=0.0).jaw_tolerance_deg() == 90.0


def _pull(mechanics: BondMechanics, seed: int = 3):
    x = np.linspace(0.0, 1000.0, 20001)  # 0.05 µm steps at 1 mm/s: 20 kHz
    t = 10.0 + x / 1000.0
    channel = ForceChannel(np.random.default_rng(seed))
    f = np.array([channel.read(mechanics.force_mN(xi), ti) for xi, ti in zip(x, t, strict=True)])
    return x, f, t


def test_the_analysis_finds_break_peak_energy_and_stiffness_from_the_curve():
    m = BondMechanics(f_break_mN=4.0, k_series_mN_um=0.2, slack_um=30.0, f_slip_mN=None)
    a = analyse_pull(*_pull(m))
    assert a.broken
    assert a.peak_mN == pytest.approx(4.0, rel=0.02)
    assert a.stiffness_mN_um == pytest.approx(0.2, rel=0.03)
    # Energy of a linear rise to 4 mN over 20 µm: 4 * 20 / 2 = 40 nJ.
    assert a.energy_nJ == pytest.approx(40.0, rel=0.05)
    assert a.break_um == pytest.approx(30.0 + 20.0, abs=0.5)


def test_a_slip_is_not_a_break_and_no_grip_is_no_force():
    slip = BondMechanics(f_break_mN=4.0, k_series_mN_um=0.2, slack_um=30.0, f_slip_mN=2.0)
    a = analyse_pull(*_pull(slip))
    assert not a.broken and a.peak_mN == pytest.approx(2.0, rel=0.03)
    nothing = BondMechanics(f_break_mN=4.0, k_series_mN_um=0.2, slack_um=2000.0, f_slip_mN=None)
    b = analyse_pull(*_pull(nothing))
    assert not b.broken and b.peak_mN < 0.3


def test_a_bond_run_is_seeded_by_its_truth_not_its_id_alone():
    # Every set numbers its bonds b0001, ...: the same id in another set is another bond and
    # must draw its own slips; the same bond must draw the same whatever else runs.
    first = np.random.default_rng(bond_seed(0, "b0006", b'{"fibers": [1]}')).random(4)
    again = np.random.default_rng(bond_seed(0, "b0006", b'{"fibers": [1]}')).random(4)
    other_set = np.random.default_rng(bond_seed(0, "b0006", b'{"fibers": [2]}')).random(4)
    other_seed = np.random.default_rng(bond_seed(1, "b0006", b'{"fibers": [1]}')).random(4)
    np.testing.assert_array_equal(first, again)
    assert not np.allclose(first, other_set)
    assert not np.allclose(first, other_seed)
