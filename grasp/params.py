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
    margin_k: float = 0.5
    """Multiple of the local 1-sigma uncertainty that "auto" tightens each condition by (0.5:
    every plan valid on the true fibres of a tuning set, for the fewest turned away)."""
    margin_um: float = 0.0
    """Tightening (µm) of Conditions 2-4 with "fixed"; 0 gives the paper's literal plan."""
    turn: Literal["eq9", "aligned"] = "eq9"
    """The turn ``jaw_tolerance_deg`` is checked after: "eq9", Eq. (9)'s (the primaries' line on
    the north and south jaws, so the angles are the β's); "aligned", the turn aligning the
    sections with their jaws best (`grasp.align.aligned_turn_rad`), which a rig run then makes
    (docs/runs.md). result.json's ``alpha_rad`` and ``stage_move`` stay Eq. (9)'s either way."""
    jaw_tolerance_deg: float = 90.0
    """Largest angle between a grasp section and its gripper's jaws after the plan's turn,
    degrees (90: no bound beyond Condition 5). The gripper's tolerance in a rig run."""

    def __post_init__(self) -> None:
        if self.margin not in ("auto", "fixed"):
            raise InputError(None, f"expected 'auto' or 'fixed', got {self.margin!r}", key="margin")
        if self.turn not in ("eq9", "aligned"):
            raise InputError(None, f"expected 'eq9' or 'aligned', got {self.turn!r}", key="turn")
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("margin", "turn"):
                continue
            if not value >= 0.0:
                raise InputError(None, f"expected a number >= 0, got {value!r}", key=f.name)
        for key in ("gamma_deg", "jaw_tolerance_deg"):
            if getattr(self, key) > 90.0:
                raise InputError(None, f"expected at most 90, got {getattr(self, key)!r}", key=key)


def load_grasp_params(path: str | Path | None) -> GraspParams:
    """Load ``[grasp]`` of a TOML config (Table I defaults when ``path`` is None)."""
    return config_from_toml(GraspParams, path, section=SECTION)
