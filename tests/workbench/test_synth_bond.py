"""Synthetic bond geometry: every case's shape, draping, dust clearance, turns and truth."""

import numpy as np
import pytest
from scipy.spatial import KDTree
from scipy.spatial.distance import pdist

from workbench.synth.bond import (
    CASES,
    SynthConfig,
    bond_truth,
    make_bond,
    outside_px,
    rotate_bond,
)
from workbench.synth.rig import random_rig

CFG = SynthConfig()


@pytest.fixture(scope="module")
def rig():
    return random_rig(np.random.default_rng(11), scale=0.5)


def _bonds(rig, case, seeds=(0, 1, 2, 3)):
    return [make_bond(np.random.default_rng(s), rig, case) for s in seeds]


def _xy_distance(points, line):
    return KDTree(line[:, :2]).query(points[:, :2])[0]


def _arc_length(line):
    return float(np.linalg.norm(np.diff(line, axis=0), axis=1).sum())


@pytest.mark.parametrize("case", CASES)
def test_truth_fields_are_valid(rig, case):
    for bond in _bonds(rig, case):
        truth = bond_truth(bond, rig)
        names = {"A", "B", "C"} if case == "triple" else {"A", "B"}
        assert set(truth.fibers) == names
        assert truth.frame == "N" and truth.case == case
        assert (truth.graspable is None) is (case != "legal")
        assert truth.top in {"A", "B"}
        assert truth.legal is (case == "legal")
        for fiber in truth.fibers.values():
            gaps = np.linalg.norm(np.diff(fiber.centerline_um, axis=0), axis=1)
            assert gaps.max() <= 5.0
            assert CFG.width_min_um <= fiber.width_um <= CFG.width_max_um
            # Draping lengthens the line a little over its flat length.
            assert CFG.length_min_um - 1 <= _arc_length(fiber.centerline_um)
            assert _arc_length(fiber.centerline_um) <= CFG.length_max_um * 1.01


@pytest.mark.parametrize("case", [c for c in CASES if c != "border"])
def test_whole_bond_in_view_with_margin(rig, case):
    from recon.camera import pixel_size_um

    margin_px = CFG.field_margin_um / pixel_size_um(rig.P_stage["C1"], np.zeros(3))
    for bond in _bonds(rig, case):
        for fiber in bond.fibers:
            assert outside_px(rig, fiber.centerline_um) < -margin_px


def test_border_bond_runs_off_both_images_with_the_crossing_inside(rig):
    for bond in _bonds(rig, "border"):
        assert max(outside_px(rig, f.centerline_um, in_both=True) for f in bond.fibers) > 0
        truth = bond_truth(bond, rig)
        assert outside_px(rig, rig.to_stage("N", truth.bond_point_um[None])) < -100
        assert not truth.legal


def test_legal_crossing_drapes_the_top_fibre(rig):
    for bond in _bonds(rig, "legal"):
        top = bond.fiber(bond.top)
        bottom = next(f for f in bond.fibers if f.name != bond.top)
        assert bond.fibers[-1] is top
        # Bottom fibre flat on the plane, at half its thickness.
        np.testing.assert_allclose(bottom.centerline_um[:, 2], bottom.thickness_um / 2)
        z = top.centerline_um[:, 2]
        assert z.max() == pytest.approx(bottom.thickness_um + top.thickness_um / 2)
        assert z.min() == pytest.approx(top.thickness_um / 2)
        # The rise is smooth: slope below 1 and the raised part only near the bottom fibre.
        slope = np.abs(np.diff(z)) / np.linalg.norm(
            np.diff(top.centerline_um[:, :2], axis=0), axis=1
        )
        assert slope.max() < 1.0
        raised = z > top.thickness_um / 2 + 1e-9
        d = _xy_distance(top.centerline_um[raised], bottom.centerline_um)
        assert d.max() <= bottom.width_um / 2 + CFG.drape_max_um


def test_legal_bond_point_is_over_the_crossing(rig):
    for bond in _bonds(rig, "legal"):
        truth = bond_truth(bond, rig, frame="N")
        p = rig.to_stage("N", truth.bond_point_um[None])
        a, b = bond.fiber("A").centerline_um, bond.fiber("B").centerline_um
        assert _xy_distance(p, a)[0] < 1.5 and _xy_distance(p, b)[0] < 1.5
        bottom = next(f for f in bond.fibers if f.name != bond.top)
        top = bond.fiber(bond.top)
        mid_z = (bottom.thickness_um / 2 + bottom.thickness_um + top.thickness_um / 2) / 2
        assert p[0, 2] == pytest.approx(mid_z, abs=0.5)


def test_legal_bond_has_four_free_ends(rig):
    for bond in _bonds(rig, "legal", seeds=range(8)):
        a, b = bond.fiber("A"), bond.fiber("B")
        for this, other in ((a, b), (b, a)):
            ends = this.centerline_um[[0, -1]]
            reach = _xy_distance(ends, other.centerline_um) - other.width_um / 2
            assert reach.min() >= CFG.min_arm_um * 0.9


def test_t_junction_has_one_end_on_the_other_fibre(rig):
    for bond in _bonds(rig, "t-junction"):
        a, b = bond.fiber("A"), bond.fiber("B")
        assert bond.top == "B"
        on_a = _xy_distance(b.centerline_um[[0]], a.centerline_um)[0]
        assert on_a <= a.width_um / 2
        far = _xy_distance(b.centerline_um[[-1]], a.centerline_um)[0]
        assert far > a.width_um / 2 + CFG.min_arm_um
        ends_a = _xy_distance(a.centerline_um[[0, -1]], b.centerline_um) - b.width_um / 2
        assert ends_a.min() >= CFG.min_arm_um * 0.9


def test_separate_fibres_keep_apart(rig):
    for bond in _bonds(rig, "separate"):
        a, b = bond.fiber("A"), bond.fiber("B")
        gap = _xy_distance(a.centerline_um, b.centerline_um).min()
        assert gap - (a.width_um + b.width_um) / 2 >= CFG.separate_gap_um


def test_triple_third_fibre_crosses_a(rig):
    for bond in _bonds(rig, "triple"):
        a, c = bond.fiber("A"), bond.fiber("C")
        assert _xy_distance(c.centerline_um, a.centerline_um).min() < 1.5


@pytest.mark.parametrize("case", ["legal", "triple"])
def test_dust_keeps_clear_of_fibres_and_is_small(rig, case):
    for bond in _bonds(rig, case):
        assert len(bond.specks) >= 5
        for speck in bond.specks:
            assert pdist(speck.outline_um).max() <= CFG.dust_max_um
            for fiber in bond.fibers:
                d = _xy_distance(
                    np.c_[speck.outline_um, np.zeros(len(speck.outline_um))], fiber.centerline_um
                )
                assert d.min() - fiber.width_um / 2 >= CFG.dust_clearance_um - 1.5


def test_rotation_turns_counter_clockwise_and_keeps_shape(rig):
    bond = make_bond(np.random.default_rng(4), rig, "legal")
    alpha = 0.7
    turned = rotate_bond(bond, alpha)
    c, s = np.cos(alpha), np.sin(alpha)
    for before, after in zip(bond.fibers, turned.fibers, strict=True):
        x, y, z = before.centerline_um.T
        np.testing.assert_allclose(after.centerline_um, np.c_[c * x - s * y, s * x + c * y, z])
        assert _arc_length(after.centerline_um) == pytest.approx(_arc_length(before.centerline_um))
    back = rotate_bond(turned, -alpha)
    np.testing.assert_allclose(
        back.fibers[0].centerline_um, bond.fibers[0].centerline_um, atol=1e-9
    )
    assert back.alpha_rad == pytest.approx(0.0)
    # +x turns towards +y: counter-clockwise seen from above (z up).
    probe = rotate_bond(bond, np.pi / 2)
    np.testing.assert_allclose(
        probe.fibers[0].centerline_um[0, 1], bond.fibers[0].centerline_um[0, 0], atol=1e-9
    )
    truth = bond_truth(turned, rig)
    before = bond_truth(bond, rig)
    p0 = rig.to_stage("N", before.bond_point_um[None])[0]
    p1 = rig.to_stage("N", truth.bond_point_um[None])[0]
    np.testing.assert_allclose(p1, [c * p0[0] - s * p0[1], s * p0[0] + c * p0[1], p0[2]], atol=1e-6)
    assert truth.extra["alpha_rad"] == pytest.approx(alpha)


def test_same_generator_same_bond_other_seed_other_bond(rig):
    a = make_bond(np.random.default_rng(9), rig, "legal")
    b = make_bond(np.random.default_rng(9), rig, "legal")
    c = make_bond(np.random.default_rng(10), rig, "legal")
    np.testing.assert_array_equal(a.fibers[0].centerline_um, b.fibers[0].centerline_um)
    assert a.fiber("A").centerline_um.shape != c.fiber("A").centerline_um.shape or not np.allclose(
        a.fiber("A").centerline_um, c.fiber("A").centerline_um
    )


def test_unknown_case_is_refused(rig):
    with pytest.raises(ValueError, match="unknown case 'cross'"):
        make_bond(np.random.default_rng(0), rig, "cross")


def test_reference_graspability_varies_over_legal_bonds(rig):
    # Crossings land anywhere along the fibres, some near an end: Table I rejects those.
    answers = []
    for k in range(12):
        bond = make_bond(np.random.default_rng([31, k]), rig, "legal")
        answers.append(bond_truth(bond, rig).graspable)
    assert set(answers) == {True, False}


SHALLOW = SynthConfig(min_crossing_deg=20.0, junction_min_deg=20.0)


def _segment_crossings(p: np.ndarray, q: np.ndarray) -> int:
    """Intersections of polylines ``p`` and ``q`` (xy), by orientation tests.

    ``q`` is nudged by a nanometre so that a crossing through a shared vertex (the generator
    poses the fibres so) counts once, as a proper intersection.
    """
    q = q + np.array([1e-3, 2e-3])

    def orient(a, b, c):
        return np.sign((b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1])
                       - (b[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0]))  # fmt: skip

    q0, q1 = q[:-1][None], q[1:][None]
    count = 0
    for start in range(0, len(p) - 1, 200):
        p0 = p[start : start + 200][:, None]
        p1 = p[start + 1 : start + 201][:, None]
        p0 = p0[: len(p1)]
        hit = (orient(p0, p1, q0) * orient(p0, p1, q1) < 0) & (
            orient(q0, q1, p0) * orient(q0, q1, p1) < 0
        )
        count += int(np.count_nonzero(hit))
    return count


def _local_angle_deg(bond) -> float:
    """Acute angle between A and B at their crossing (tangents over +-10 µm)."""
    a, b = bond.fiber("A").centerline_um[:, :2], bond.fiber("B").centerline_um[:, :2]
    distance, j = KDTree(b).query(a)
    i = int(np.argmin(distance))
    k = int(j[i])
    ta, tb = (
        a[min(i + 4, len(a) - 1)] - a[max(i - 4, 0)],
        b[min(k + 4, len(b) - 1)] - b[max(k - 4, 0)],
    )
    cos = abs(ta @ tb) / np.linalg.norm(ta) / np.linalg.norm(tb)
    return float(np.rad2deg(np.arccos(min(cos, 1.0))))


def test_shallow_legal_crossings_cross_once_with_four_clear_ends(rig):
    from workbench.synth.bond import END_GAP_UM

    angles = []
    for k in range(16):
        bond = make_bond(np.random.default_rng([77, k]), rig, "legal", config=SHALLOW)
        a, b = bond.fiber("A"), bond.fiber("B")
        assert _segment_crossings(a.centerline_um[:, :2], b.centerline_um[:, :2]) == 1
        for this, other in ((a, b), (b, a)):
            gap = _xy_distance(this.centerline_um[[0, -1]], other.centerline_um)
            assert gap.min() - (this.width_um + other.width_um) / 2 >= END_GAP_UM - 0.5
        angles.append(_local_angle_deg(bond))
    # Drawn on demand from 20 degrees up: shallow ones among them, none below.
    assert 19.0 <= min(angles) < 25.0 and max(angles) > 50.0


def test_crossing_count_sees_a_double_crossing():
    from workbench.synth.bond import _contact_runs, _crossings, _Line

    x = np.arange(0.0, 1000.0, 2.5)
    straight = _Line("A", np.c_[x, np.zeros_like(x)], 30.0, 5.0)
    once = _Line("B", np.c_[x, 0.3 * (x - 500.0)], 30.0, 5.0)
    # Crosses at x = 400 and x = 600 and stays within 20 µm in between: one contact run.
    twice = _Line("B", np.c_[x, 0.002 * (x - 500.0) ** 2 - 20.0], 30.0, 5.0)
    assert _segment_crossings(twice.xy, straight.xy) == 2
    # One stretch of contact, so counting contacts alone would pass it as one crossing.
    assert _contact_runs(twice, straight, 80.0) == 1
    assert _crossings(once, straight, 80.0) == 1 and _crossings(straight, once, 80.0) == 1
    assert _crossings(twice, straight, 80.0) == 2 and _crossings(straight, twice, 80.0) == 2


def test_t_junctions_meet_a_from_the_least_junction_angle_up(rig):
    angles = []
    for k in range(8):
        bond = make_bond(np.random.default_rng([78, k]), rig, "t-junction", config=SHALLOW)
        a, b = bond.fiber("A").centerline_um[:, :2], bond.fiber("B").centerline_um[:, :2]
        i = int(KDTree(a).query(b[0])[1])
        ta, tb = a[min(i + 4, len(a) - 1)] - a[max(i - 4, 0)], b[8] - b[0]
        cos = abs(ta @ tb) / np.linalg.norm(ta) / np.linalg.norm(tb)
        angles.append(float(np.rad2deg(np.arccos(min(cos, 1.0)))))
    assert min(angles) >= 18.0 and min(angles) < 40.0
    with pytest.raises(ValueError, match="junction_min_deg"):
        SynthConfig(junction_min_deg=95.0)
