"""Grasp search parameters (Table I), named as in ``result.json``'s ``params``."""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path
from typing import Literal

from recon.errors import InputError
from recon.io.config import config_from_toml

SECTION = "grasp"


THRESHOLD_KEYS = ("gamma_deg", "l_grasp_um", "d_p_um", "d_s_um", "d_e_um", "d_a_um")
"""The Table I thresholds (the rest of `GraspParams` is the planning margin)."""


@dataclass(frozen=True)
class GraspParams:
    """Conditions 2-5 of Section III.D with the paper's Table I values."""

    gamma_deg: float = 30.0
    """Largest β of a grasp section, Condition 5 (degrees)."""
    l_grasp_um: float = 200.0
    """Length of the grasp section between the jaws, Condition 5 (µm)."""
    d_p_um: float = 100.0
    """Least distance from the bond point to a primary grasp point, Condition 2 (µm)."""
    d_s_um: float = 350.0
    """Least distance from the bond point to the secondary grasp point, Condition 2 (µm)."""
    d_e_um: float = 100.0
    """Least distance from a grasp point to the nearer end of its fibre, Condition 4 (µm)."""
    d_a_um: float = 500.0
    """Least distance from a grasp point to any point of the other fibre, Condition 3 (µm)."""
    margin: Literal["auto", "fixed"] = "auto"
    """How Conditions 2-5 are tightened against reconstruction error: "auto", by ``margin_k``
    times the local uncertainty of the reconstruction; "fixed", by ``margin_um`` everywhere."""
    margin_k: float = 3.0
    """Multiple of the local 1-sigma uncertainty that "auto" tightens each condition by (3: the
    reconstruction's per-point errors lie within 3 sigma for 99 % of points on a tuning set,
    seed 9911, where k = 2 was the smallest with every one of 54 plans valid on the true
    fibres; docs/benchmarks.md, issue 9)."""
    margin_um: float = 0.0
    """Tightening (µm) of Conditions 2-4 with "fixed"; 0 gives the paper's literal plan."""
    turn: Literal["eq9", "aligned", "least-squares"] = "eq9"
    """The turn ``jaw_tolerance_deg`` is checked after, and what it bounds: "eq9", Eq. (9)'s
    (the primaries' line on the north and south jaws, so the angles are the β's; the largest
    is bounded); "aligned", the turn making the largest section-to-jaw angle least
    (`grasp.align.aligned_turn_rad`; the largest is bounded); "least-squares", the turn making
    the sum of the three squared angles least (`grasp.align.least_squares_turn_rad`; their
    root mean square is bounded). A rig run makes the turn named here (docs/runs.md).
    result.json's ``alpha_rad`` and ``stage_move`` stay Eq. (9)'s whatever it is."""
    jaw_tolerance_deg: float = 90.0
    """Bound on the sections' angles to their jaws after the plan's turn, degrees (the largest
    angle, or with "least-squares" their root mean square; 90: no bound beyond Condition 5).
    The gripper's tolerance in a rig run."""
    objective: Literal["distance", "alignment"] = "distance"
    """What chooses among the combinations the conditions admit: "distance", Condition 1's
    smallest summed distance (the paper); "alignment", the least angle to the jaws after the
    turn (the measure ``turn`` bounds), plans within ``align_resolution_deg`` of the least
    counted as equal and Condition 1 choosing among them (docs/runs.md)."""
    align_resolution_deg: float = 1.0
    """With ``objective = "alignment"``: how much worse than the best alignment a plan may be
    and still count as aligned as well, degrees (below it the reconstruction's section
    directions cannot tell plans apart; docs/runs.md)."""

    straightness_deg: float = 90.0
    """Largest angle between the middle quarter of a grasp section (its central
    ``l_grasp_um / 4``) and the whole section's chord, degrees; candidates bent more within
    their section are not grasped (90: no bound, the paper's). The chord is Condition 5's
    direction; where the fibre kinks within the section the jaws' middle meets it at another
    angle than the chord's (docs/runs.md)."""

    def __post_init__(self) -> None:
        if self.margin not in ("auto", "fixed"):
            raise InputError(None, f"expected 'auto' or 'fixed', got {self.margin!r}", key="margin")
        if self.turn not in ("eq9", "aligned", "least-squares"):
            raise InputError(
                None, f"expected 'eq9', 'aligned' or 'least-squares', got {self.turn!r}", key="turn"
            )
        if self.objective not in ("distance", "alignment"):
            raise InputError(
                None, f"expected 'distance' or 'alignment', got {self.objective!r}", key="objective"
            )
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("margin", "turn", "objective"):
                continue
            if not value >= 0.0:
                raise InputError(None, f"expected a number >= 0, got {value!r}", key=f.name)
        for key in ("gamma_deg", "jaw_tolerance_deg", "align_resolution_deg", "straightness_deg"):
            if getattr(self, key) > 90.0:
                raise InputError(None, f"expected at most 90, got {getattr(self, key)!r}", key=key)


def load_grasp_params(path: str | Path | None) -> GraspParams:
    """Load ``[grasp]`` of a TOML config (Table I defaults when ``path`` is None)."""
    return config_from_toml(GraspParams, path, section=SECTION)
