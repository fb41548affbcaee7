"""The grasp step: search (III.D), alignment turn and frame transfer (III.E) for one bond."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np

from grasp.align import (
    alignment_angle_rad,
    apply_stage_move,
    centring_shift_um,
    in_view,
    rotation_z,
    turn_points,
)
from grasp.conditions import Uncertainty, beta_deg, condition_margins
from grasp.params import GraspParams
from grasp.search import DEFAULT_SPACING_UM, search_grasp, search_grasp_brute_force
from grasp.transfer import gripper_targets, stage_axis_um, transfer_points
from recon.errors import InputError
from recon.io.calib import Calibration
from recon.polyline import arc_length_um, point_at_arc_length, project_arc_length_um
from recon.reasons import Reason
from recon.types import Fibers3D

logger = logging.getLogger("fiberbond.grasp.plan")

DEFAULT_VIEW_MARGIN_UM = 25.0
#: Spacing of the grasp points the reference (brute-force) search tries on true fibres, µm.
REFERENCE_SPACING_UM = 5.0


@dataclass(frozen=True)
class GraspResult:
    """A bond's grasp plan in the fibres' frame, or why it has none.

    ``primary[0]`` is the north gripper's point: of the two primaries, the one with the larger
    y in frame N after the alignment turn; ``primary[1]`` is the south gripper's. The ``*_after``
    points are predicted for after the centring shift and the turn, and ``targets`` are for
    them; both need the calibration's stage axis (else None and empty).
    ``centring_shift_um`` is zero when the turned bond stays in both views.
    """

    frame: str
    graspable: bool
    reason: Reason | None  # an ungraspable reason code, None when graspable
    primary_fiber: Literal["A", "B"] | None
    primary: np.ndarray | None  # (2, 3) µm, north's then south's
    secondary: np.ndarray | None  # (3,) µm, the west gripper's point
    beta_deg: np.ndarray | None  # (3,) β of primary[0], primary[1] and the secondary
    summed_distance_um: float | None  # Condition 1
    alpha_rad: float | None  # stage turn of Eq. (9), counter-clockwise seen from above
    centring_shift_um: np.ndarray | None  # (3,) µm, xy-stage move (dx, dy, 0) before the turn, N
    primary_after: np.ndarray | None  # (2, 3) µm, primary predicted after shift and turn
    secondary_after: np.ndarray | None  # (3,) µm, secondary predicted after shift and turn
    bond_point_after: np.ndarray | None  # (3,) µm, bond point predicted after shift and turn
    targets: dict[str, np.ndarray] = field(default_factory=dict)  # frame -> (3,) sensor target
    slack: dict[str, float] | None = None  # `ConditionMargins.slack` on the planned fibres


def plan_grasp(
    fibers: Fibers3D,
    params: GraspParams,
    calib: Calibration | None,
    *,
    spacing_um: float = DEFAULT_SPACING_UM,
    view_margin_um: float = DEFAULT_VIEW_MARGIN_UM,
) -> GraspResult:
    """Plan the grasp of a reconstructed bond: points, stage turn, gripper targets.

    The grasp points come from `grasp.search.search_grasp`. The stage turn α of Eq. (9) is
    computed in frame N (the points are transferred there when the fibres are in another
    frame). With a calibration holding the stage axis, the turn is modelled as a rotation
    about that axis; if the turned bond would leave either camera's view (keeping
    ``view_margin_um`` from the border), it is first centred on the axis with the xy stage. The
    targets are the sensor positions for the points *after* the shift and the turn
    (Eqs. 10-11 and the tool offsets), for every gripper frame the calibration has; without a
    stage axis nothing after the turn is predicted and there are no targets.

    Parameters
    ----------
    fibers : the bond's two fibres and bond point in one frame.
    params : Table I thresholds.
    calib : the calibration, or None (then the fibres must be in frame N).
    spacing_um : resampling step of the search.
    view_margin_um : least distance of the turned bond from the image border.
    """
    if calib is None and fibers.frame != "N":
        raise InputError(
            None, f"fibres are in frame {fibers.frame!r}; alignment needs frame N or a calibration"
        )
    outcome = search_grasp(
        fibers.fiber_a_um,
        fibers.fiber_b_um,
        fibers.bond_point_um,
        params,
        spacing_um=spacing_um,
        uncertainty=uncertainty_of(fibers),
    )
    choice = outcome.choice
    if choice is None:
        return GraspResult(
            frame=fibers.frame,
            graspable=False,
            reason=outcome.reason,
            primary_fiber=None,
            primary=None,
            secondary=None,
            beta_deg=None,
            summed_distance_um=None,
            alpha_rad=None,
            centring_shift_um=None,
            primary_after=None,
            secondary_after=None,
            bond_point_after=None,
        )
    grasp_points = np.vstack([choice.primary_um, choice.secondary_um])
    in_n = _to_frame(calib, grasp_points, fibers.frame, "N")
    alpha = alignment_angle_rad(in_n[:2, :2], in_n[2, :2])
    turned_y = (in_n[:2] @ rotation_z(alpha).T)[:, 1]
    order = [0, 1] if turned_y[0] >= turned_y[1] else [1, 0]
    primary = choice.primary_um[order]
    chord = choice.chord_rad[[*order, 2]]
    shift_n = primary_after = secondary_after = bond_after = None
    targets: dict[str, np.ndarray] = {}
    if calib is not None and calib.stage is not None:
        # The stage move is defined in frame N (FORMATS.md, stage_move): predict there.
        point, direction = stage_axis_um(calib, "N")
        bond = _to_frame(
            calib, np.vstack([fibers.fiber_a_um, fibers.fiber_b_um]), fibers.frame, "N"
        )
        cameras = calib.camera_pair("N")
        margin_px = view_margin_um / calib.pixel_size_um()

        def visible(points_um: np.ndarray) -> bool:
            turned = turn_points(points_um, alpha, point, direction)
            return in_view(cameras, calib.image_size, turned, margin_px=margin_px)

        shift_n = np.zeros(3)
        if not visible(bond):
            shift_n = centring_shift_um(bond, point, direction)
            if not visible(bond + shift_n):
                logger.warning("the bond leaves the view when turned even after centring")
        bond_point_n = _to_frame(calib, fibers.bond_point_um[None], fibers.frame, "N")
        after_n = apply_stage_move(
            np.vstack([in_n[order], in_n[2], bond_point_n]), shift_n[:2], alpha, point, direction
        )
        after = _to_frame(calib, after_n, "N", fibers.frame)
        primary_after, secondary_after, bond_after = after[:2], after[2], after[3]
        targets = gripper_targets(calib, "N", after_n[:2], after_n[2])
    own, other = (
        (fibers.fiber_a_um, fibers.fiber_b_um)
        if choice.primary_fiber == "A"
        else (fibers.fiber_b_um, fibers.fiber_a_um)
    )
    margins = condition_margins(
        own, other, fibers.bond_point_um, primary, choice.secondary_um, params
    )
    return GraspResult(
        frame=fibers.frame,
        graspable=True,
        reason=None,
        primary_fiber=choice.primary_fiber,
        primary=primary,
        secondary=choice.secondary_um,
        beta_deg=beta_deg(primary, chord),
        summed_distance_um=choice.summed_distance_um,
        alpha_rad=float(alpha),
        centring_shift_um=shift_n,
        primary_after=primary_after,
        secondary_after=secondary_after,
        bond_point_after=bond_after,
        targets=targets,
        slack=margins.slack(),
    )


def uncertainty_of(fibers: Fibers3D) -> Uncertainty | None:
    """The reconstruction's uncertainty for the search's margin (None if it has none)."""
    if fibers.sigma_a_um is None or fibers.sigma_b_um is None or fibers.sigma_bond_um is None:
        return None
    return Uncertainty(fibers.sigma_a_um, fibers.sigma_b_um, fibers.sigma_bond_um)


def reference_graspable(
    fiber_a_um: np.ndarray,
    fiber_b_um: np.ndarray,
    bond_point_um: np.ndarray,
    params: GraspParams | None = None,
) -> bool:
    """Answer truth.json's ``graspable``: do the conditions hold on the true centrelines?

    Answered by the brute-force search over every triple (`search_grasp_brute_force`), not
    the pruned search `plan_grasp` uses, so a truth never inherits a pruning fault of the
    search it is used to check. Grasp points are taken every `REFERENCE_SPACING_UM` along the
    fibres (truth centrelines are sampled at most 5 µm apart), which keeps the cubic search
    near 0.4 s per bond.

    The paper's literal conditions: no margin, whatever ``params`` says.

    Parameters
    ----------
    fiber_a_um, fiber_b_um : (N, 3), (M, 3) true centrelines; bond_point_um : (3,).
    params : thresholds, Table I by default.
    """
    literal = replace(params or GraspParams(), margin="fixed", margin_um=0.0)
    outcome = search_grasp_brute_force(
        fiber_a_um, fiber_b_um, bond_point_um, literal, spacing_um=REFERENCE_SPACING_UM
    )
    return outcome.choice is not None


def grasp_to_json(result: GraspResult) -> dict[str, Any] | None:
    """Return result.json's ``grasp`` object for a plan (None when ungraspable)."""
    if not result.graspable or result.primary is None or result.secondary is None:
        return None
    after_turn = {}
    if (
        result.primary_after is not None
        and result.secondary_after is not None
        and result.bond_point_after is not None
    ):
        after_turn["after_turn"] = {
            "primary": result.primary_after.tolist(),
            "secondary": result.secondary_after.tolist(),
            "bond_point": result.bond_point_after.tolist(),
        }
    return {
        "primary_fiber": result.primary_fiber,
        "primary": result.primary.tolist(),
        "secondary": result.secondary.tolist(),
        "beta_deg": np.asarray(result.beta_deg).tolist(),
        "summed_distance_um": result.summed_distance_um,
        **({} if result.slack is None else {"slack": result.slack}),
        **after_turn,
        "targets": {f: v.tolist() for f, v in result.targets.items()},
    }


def stage_move_to_json(result: GraspResult) -> dict[str, Any] | None:
    """Return result.json's ``stage_move`` for a plan (None without a turn prediction)."""
    if result.centring_shift_um is None or result.alpha_rad is None:
        return None
    return {
        "xy_shift_um": result.centring_shift_um[:2].tolist(),
        "alpha_rad": result.alpha_rad,
    }


def grasp_sections_rad(
    fibers_um: dict[str, np.ndarray],
    primary_fiber: str,
    primary_um: np.ndarray,
    secondary_um: np.ndarray,
    l_grasp_um: float,
    calib: Calibration | None,
    frame: str,
) -> np.ndarray:
    """Return the xy directions in frame N of a plan's three grasp sections, (3,) radians.

    Each section (Condition 5) is the chord of length ``l_grasp_um`` centred on the point's
    nearest point of its own fibre, as the search measures it; in another frame than N its two
    ends are carried to N (the jaws' frame). Order: ``primary_um``'s two, then the secondary.

    Parameters
    ----------
    fibers_um : the bond's fibres by name ("A", "B"), (K, 3) each, in ``frame``.
    primary_fiber : the name of the primary fibre; the other is the secondary.
    primary_um : (2, 3), secondary_um : (3,) the grasp points in ``frame``.
    """
    other = next(name for name in fibers_um if name != primary_fiber)
    points = np.vstack([primary_um, secondary_um])
    lines = (fibers_um[primary_fiber], fibers_um[primary_fiber], fibers_um[other])
    ends = np.empty((2, 3, 3))
    for i, (p, line) in enumerate(zip(points, lines, strict=True)):
        s = arc_length_um(line)
        at = project_arc_length_um(p[None], line)[0]
        ends[:, i] = point_at_arc_length(line, s, np.array([at - l_grasp_um / 2,
                                                            at + l_grasp_um / 2]))  # fmt: skip
    ends = _to_frame(calib, ends.reshape(6, 3), frame, "N").reshape(2, 3, 3)
    d = ends[1, :, :2] - ends[0, :, :2]
    return np.mod(np.arctan2(d[:, 1], d[:, 0]), np.pi)


def _to_frame(calib: Calibration | None, points_um: np.ndarray, src: str, dst: str) -> np.ndarray:
    if src == dst:
        return points_um
    if calib is None:
        raise InputError(None, f"mapping frame {src!r} to {dst!r} needs a calibration")
    return transfer_points(calib, points_um, src, dst)
