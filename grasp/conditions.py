"""The grasp conditions of Section III.D: candidate sets (Eqs. 6-7), β angles and margins."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grasp.geometry import chord_angle_rad, clear_of_polyline, line_angle_between_rad
from grasp.params import GraspParams
from recon.polyline import (
    arc_length_um,
    point_at_arc_length,
    polyline_distance_um,
    project_arc_length_um,
)


@dataclass(frozen=True)
class FiberCandidates:
    """One fibre's resampled vertices and which of them may be grasped (Eqs. 6-7)."""

    points_um: np.ndarray  # (K, 3) vertices resampled on the fibre, end to end
    s_um: np.ndarray  # (K,) arc length along the fibre
    bond_distance_um: np.ndarray  # (K,) d(M, M_b), Conditions 1-2
    side: np.ndarray  # (K,) int8: -1 before the bond point along the fibre, +1 after, 0 at it
    chord_rad: np.ndarray  # (K,) xy direction of the grasp section in [0, π), NaN if none
    primary: np.ndarray  # (K,) bool, member of X_prim (Eq. 6)
    secondary: np.ndarray  # (K,) bool, member of X_sec (Eq. 7)


@dataclass(frozen=True)
class Uncertainty:
    """1-sigma reconstruction uncertainty of a bond, µm, as `recon.types.Fibers3D` holds it."""

    fiber_a_um: np.ndarray  # (N,) per vertex of A
    fiber_b_um: np.ndarray  # (M,) per vertex of B
    bond_point_um: float


@dataclass(frozen=True)
class Margin:
    """How far Conditions 2-5 are tightened: ``k`` sigma of the local uncertainty plus a fixed
    ``fixed_um``; Condition 5's γ by ``angle_deg``. Zero everywhere is the paper's plan."""

    k: float = 0.0
    fixed_um: float = 0.0
    own_sigma_um: np.ndarray | None = None  # (N,) per vertex of the fibre
    other_sigma_um: float = 0.0  # typical (median) uncertainty of the other fibre
    bond_sigma_um: float = 0.0
    angle_deg: float = 0.0


def plan_margins(params: GraspParams, uncertainty: Uncertainty | None) -> tuple[Margin, Margin]:
    """The margins of fibre A and of B for ``params.margin`` ("auto" or "fixed").

    "auto" tightens a condition by ``margin_k`` times the combined 1-sigma uncertainty of the
    two points it compares (Condition 2: the point and the bond point; 3: the point and the
    other fibre; 4: the point and its fibre's nearer end); without an uncertainty (true
    fibres) it tightens nothing. "fixed" tightens every distance by ``margin_um``. γ is
    tightened by the turn of a grasp section whose ends move sideways by the margin in
    opposite directions, atan(2 m / l_grasp).
    """
    if params.margin == "fixed":
        m = params.margin_um
        angle = float(np.rad2deg(np.arctan2(2 * m, params.l_grasp_um)))
        fixed = Margin(fixed_um=m, angle_deg=angle)
        return fixed, fixed
    if uncertainty is None:
        return Margin(), Margin()
    k = params.margin_k
    sa, sb = uncertainty.fiber_a_um, uncertainty.fiber_b_um
    typical = float(np.median(np.r_[sa, sb]))
    angle = float(np.rad2deg(np.arctan2(2 * k * typical, params.l_grasp_um)))
    bond = uncertainty.bond_point_um

    def margin(own: np.ndarray, other: np.ndarray) -> Margin:
        return Margin(k, 0.0, own, float(np.median(other)), bond, angle)

    return margin(sa, sb), margin(sb, sa)


def fiber_candidates(
    fiber_um: np.ndarray,
    other_um: np.ndarray,
    bond_point_um: np.ndarray,
    params: GraspParams,
    *,
    spacing_um: float,
    margin: Margin | None = None,
) -> FiberCandidates:
    """Build X_prim and X_sec of Eqs. (6)-(7) for one fibre of the bond.

    The fibre is resampled at ``spacing_um``; its vertices are the candidates. Condition 2
    compares d(M, M_b) with d_p (primary) and d_s (secondary); Condition 4 compares the
    distance to the nearer end of the same fibre with d_e; Condition 3 compares the distance to
    every point of the other fibre with d_a, answered by `clear_of_polyline` (KD-tree
    queries over the other fibre resampled as densely, settled on its segments where close).
    Grasp sections are measured on the given polyline. With ``params.straightness_deg`` below
    90 a vertex whose section's middle quarter lies more than that off the section's chord is
    no candidate (not in the paper: the rig planning's, docs/runs.md).

    Parameters
    ----------
    fiber_um : (N, 3) the fibre, end to end.
    other_um : (M, 3) the other fibre.
    bond_point_um : (3,) the bond point M_b.
    params : the thresholds.
    spacing_um : resampling step.
    margin : how far each condition is tightened (`plan_margins`); None for the paper's.
    """
    margin = margin or Margin()
    s_own = arc_length_um(fiber_um)
    s = np.linspace(0.0, s_own[-1], max(int(np.ceil(s_own[-1] / spacing_um)), 1) + 1)
    points = point_at_arc_length(fiber_um, s_own, s)
    bond_distance = np.linalg.norm(points - bond_point_um, axis=1)
    end_distance = np.minimum(
        np.linalg.norm(points - fiber_um[0], axis=1),
        np.linalg.norm(points - fiber_um[-1], axis=1),
    )
    own_sigma = (
        np.zeros(len(s))
        if margin.own_sigma_um is None
        else np.interp(s, s_own, margin.own_sigma_um)
    )
    end_sigma = (
        0.0 if margin.own_sigma_um is None
        else np.where(s <= s_own[-1] / 2, margin.own_sigma_um[0], margin.own_sigma_um[-1])
    )  # fmt: skip
    tight_bond = margin.k * np.hypot(own_sigma, margin.bond_sigma_um) + margin.fixed_um
    tight_adjacent = margin.k * np.hypot(own_sigma, margin.other_sigma_um) + margin.fixed_um
    tight_end = margin.k * np.hypot(own_sigma, end_sigma) + margin.fixed_um
    d_a = params.d_a_um + tight_adjacent
    adjacent = clear_of_polyline(points, other_um, d_a, spacing_um=spacing_um)
    common = (end_distance >= params.d_e_um + tight_end) & adjacent
    chord = chord_angle_rad(fiber_um, s_own, s, params.l_grasp_um)
    if params.straightness_deg < 90.0:
        middle = chord_angle_rad(fiber_um, s_own, s, params.l_grasp_um / 4)
        bent = ~(line_angle_between_rad(chord, middle) <= np.deg2rad(params.straightness_deg))
        common &= ~bent
    s_bond = project_arc_length_um(bond_point_um, fiber_um)[0]
    return FiberCandidates(
        points_um=points,
        s_um=s,
        bond_distance_um=bond_distance,
        side=np.sign(s - s_bond).astype(np.int8),
        chord_rad=chord,
        primary=common & (bond_distance >= params.d_p_um + tight_bond),
        secondary=common & (bond_distance >= params.d_s_um + tight_bond),
    )


def beta_deg(primary_um: np.ndarray, chord_rad: np.ndarray) -> np.ndarray:
    """Return the β angles of Condition 5 (Fig. 3a), (3,) degrees.

    Parameters
    ----------
    primary_um : (2, 3) the two primary points; their xy line is the reference.
    chord_rad : (3,) xy directions of the grasp sections of the two primaries and the secondary.

    Returns
    -------
    (3,) for each primary the angle between its section and the line, for the secondary 90
    degrees minus that angle; NaN where a section has no xy direction.
    """
    d = primary_um[1, :2] - primary_um[0, :2]
    line = np.arctan2(d[1], d[0])
    angle = np.rad2deg(line_angle_between_rad(chord_rad, line))
    return np.array([angle[0], angle[1], 90.0 - angle[2]])


@dataclass(frozen=True)
class ConditionMargins:
    """How far a grasp satisfies each condition; a condition holds where its margin is >= 0."""

    bond_um: np.ndarray  # (3,) d(M, M_b) minus d_p, d_p, d_s (Condition 2)
    adjacent_um: np.ndarray  # (3,) distance to the other fibre minus d_a (Condition 3)
    end_um: np.ndarray  # (3,) distance to the nearer end of its fibre minus d_e (Condition 4)
    beta_deg: np.ndarray  # (3,) β of the two primaries and the secondary (Condition 5)
    straight_deg: np.ndarray  # (3,) γ minus β (Condition 5)
    opposite_sides: bool  # the primaries lie on opposite sides of the bond along their fibre

    def slack(self) -> dict[str, float]:
        """Return per condition the slack at its binding point, result.json's ``grasp.slack``.

        Condition 2: least d(M, M_b) - d_p (primaries) or - d_s (secondary); 3: least distance
        to the other fibre - d_a; 4: least distance to the fibre's nearer end - d_e (µm);
        5: least γ - β (degrees). Negative where the condition fails.
        """
        return {
            "condition_2_um": float(self.bond_um.min()),
            "condition_3_um": float(self.adjacent_um.min()),
            "condition_4_um": float(self.end_um.min()),
            "condition_5_deg": float(self.straight_deg.min()),
        }

    def holds(self, *, tol_um: float = 0.0, tol_deg: float = 0.0) -> bool:
        """Return whether every condition holds, allowing the given tolerances."""
        spatial = np.concatenate([self.bond_um, self.adjacent_um, self.end_um])
        return bool(
            self.opposite_sides
            and np.all(spatial >= -tol_um)
            and np.all(self.straight_deg >= -tol_deg)
        )


def condition_margins(
    primary_fiber_um: np.ndarray,
    secondary_fiber_um: np.ndarray,
    bond_point_um: np.ndarray,
    primary_um: np.ndarray,
    secondary_um: np.ndarray,
    params: GraspParams,
) -> ConditionMargins:
    """Measure Conditions 2-5 of a grasp on given polylines, independently of the search.

    Distances to the other fibre are exact point-to-segment distances; each point's grasp
    section is centred on its nearest point on its own fibre.

    Parameters
    ----------
    primary_fiber_um, secondary_fiber_um : (N, 3), (M, 3) polylines of the two fibres.
    bond_point_um : (3,) M_b.
    primary_um : (2, 3) the primary points; secondary_um : (3,) the secondary point.
    params : the thresholds.
    """
    points = np.vstack([primary_um, secondary_um])
    own = (primary_fiber_um, primary_fiber_um, secondary_fiber_um)
    other = (secondary_fiber_um, secondary_fiber_um, primary_fiber_um)
    bond = np.linalg.norm(points - bond_point_um, axis=1)
    adjacent = np.array([polyline_distance_um(p, o)[0] for p, o in zip(points, other, strict=True)])
    end = np.array(
        [
            min(np.linalg.norm(p - f[0]), np.linalg.norm(p - f[-1]))
            for p, f in zip(points, own, strict=True)
        ]
    )
    chord = np.empty(3)
    for i, (p, f) in enumerate(zip(points, own, strict=True)):
        s = arc_length_um(f)
        at = project_arc_length_um(p, f)
        chord[i] = chord_angle_rad(f, s, at, params.l_grasp_um)[0]
    s_prim = project_arc_length_um(primary_um, primary_fiber_um)
    s_bond = project_arc_length_um(bond_point_um, primary_fiber_um)[0]
    beta = beta_deg(primary_um, chord)
    return ConditionMargins(
        bond_um=bond - np.array([params.d_p_um, params.d_p_um, params.d_s_um]),
        adjacent_um=adjacent - params.d_a_um,
        end_um=end - params.d_e_um,
        beta_deg=beta,
        straight_deg=np.where(np.isnan(beta), -np.inf, params.gamma_deg - beta),
        opposite_sides=bool((s_prim[0] - s_bond) * (s_prim[1] - s_bond) < 0),
    )
