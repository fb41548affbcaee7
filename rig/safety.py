"""Collision checks: single-axis gripper path segments against the other grippers' keep-out boxes.

Everything here is in one common frame (µm) shared by the three manipulators; each manipulator
maps its sensor readings into it with its ``common_from_sensor`` rigid map (rig config).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rig.errors import CollisionError


@dataclass(frozen=True)
class KeepOut:
    """An axis-aligned box around a gripper's jaws, in the common frame."""

    name: str
    centre_um: np.ndarray  # (3,) box centre
    half_um: np.ndarray  # (3,) half extents, >= 0


def segment_hits_box(p0: np.ndarray, p1: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
    """Whether the segment ``p0``-``p1`` (3,) meets the closed box ``[lo, hi]`` (slab test)."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    d = p1 - p0
    t0, t1 = 0.0, 1.0
    for k in range(3):
        if abs(d[k]) < 1e-12:
            if p0[k] < lo[k] or p0[k] > hi[k]:
                return False
            continue
        a, b = (lo[k] - p0[k]) / d[k], (hi[k] - p0[k]) / d[k]
        t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
        if t0 > t1:
            return False
    return True


def check_segment(mover: KeepOut, end_um: np.ndarray, others: Sequence[KeepOut]) -> None:
    """Raise ``CollisionError`` if ``mover``'s box, swept to ``end_um``, meets another box.

    The sweep of one box along a segment meets a second box exactly when the segment of its
    centre meets the second box grown by the first one's half extents (Minkowski sum).
    """
    for other in others:
        grow = np.asarray(mover.half_um) + np.asarray(other.half_um)
        lo, hi = other.centre_um - grow, other.centre_um + grow
        if segment_hits_box(mover.centre_um, end_um, lo, hi):
            raise CollisionError(
                f"gripper {mover.name}: path {np.round(mover.centre_um, 1).tolist()} -> "
                f"{np.round(end_um, 1).tolist()} µm enters the keep-out box of {other.name}"
            )


def check_region(mover: KeepOut, corners_um: np.ndarray, others: Sequence[KeepOut]) -> None:
    """Raise ``CollisionError`` if ``mover``'s box, anywhere in a region, meets another box.

    For a move of several axes at once: each coordinate runs monotonically from start to end
    (at its own speed), so the path stays in the box they span; ``corners_um`` (K, 3) are that
    box's corners mapped into the common frame, and their bounding box, grown by both half
    extents, is tested against each other box (conservative).
    """
    corners = np.asarray(corners_um, float).reshape(-1, 3)
    for other in others:
        grow = np.asarray(mover.half_um) + np.asarray(other.half_um)
        lo, hi = corners.min(axis=0) - grow, corners.max(axis=0) + grow
        if np.all(other.centre_um >= lo) and np.all(other.centre_um <= hi):
            raise CollisionError(
                f"gripper {mover.name}: moving within {np.round(corners.min(0), 1).tolist()} .. "
                f"{np.round(corners.max(0), 1).tolist()} µm enters the keep-out box of {other.name}"
            )
