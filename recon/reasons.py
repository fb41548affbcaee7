"""Reason codes for an illegal or ungraspable bond, exactly as ``result.json`` spells them."""

from typing import Literal

Reason = Literal[
    "no-object",  # nothing bright enough at the low threshold T
    "several-objects",  # more than one object larger than D at T
    "out-of-view",  # the bond touches the image border
    "end-points",  # the skeleton does not have four end points
    "branch-points",  # none, more than two, or two further apart than W
    "pairing",  # the fibres could not be paired between the two views
    "correspondence",  # too few point correspondences to triangulate a fibre
    "no-primary-points",  # no fibre has points satisfying Conditions 2-4 for the primary grasp
    "no-secondary-point",  # no fibre has points satisfying Conditions 2-4 for the secondary grasp
    "no-straight-combination",  # no combination satisfies Condition 5
]

ILLEGAL_REASONS: tuple[Reason, ...] = (
    "no-object",
    "several-objects",
    "out-of-view",
    "end-points",
    "branch-points",
    "pairing",
    "correspondence",
)
UNGRASPABLE_REASONS: tuple[Reason, ...] = (
    "no-primary-points",
    "no-secondary-point",
    "no-straight-combination",
)
