"""Segment/box tests and the swept keep-out check, on hand-checkable boxes."""

from __future__ import annotations

import numpy as np
import pytest

from rig.errors import CollisionError
from rig.safety import KeepOut, check_segment, segment_hits_box

LO, HI = np.zeros(3), np.ones(3)


@pytest.mark.parametrize(
    ("p0", "p1", "hit"),
    [
        ((-1, 0.5, 0.5), (2, 0.5, 0.5), True),  # straight through
        ((-1, 0.5, 0.5), (-0.1, 0.5, 0.5), False),  # stops short
        ((0.5, 0.5, 0.5), (0.6, 0.5, 0.5), True),  # inside
        ((-1, 1.5, 0.5), (2, 1.5, 0.5), False),  # passes beside
        ((-1, -1, 0.5), (2, 2, 0.5), True),  # diagonal through
        ((-1, 0.0, 0.5), (0.0, -1.0, 0.5), False),  # cuts the corner's outside
        ((1, 1, 1), (2, 2, 2), True),  # touches a corner
    ],
)
def test_segment_hits_box(p0, p1, hit):
    assert segment_hits_box(np.array(p0, float), np.array(p1, float), LO, HI) is hit


def test_swept_box_against_others():
    half = np.full(3, 100.0)
    north = KeepOut("N", np.array([0.0, 1000.0, 0.0]), half)
    south = KeepOut("S", np.array([0.0, -1000.0, 0.0]), half)
    # Two 200 µm boxes collide when their centres come closer than 200 µm on every axis.
    with pytest.raises(CollisionError, match="S"):
        check_segment(north, np.array([0.0, -850.0, 0.0]), [south])
    check_segment(north, np.array([0.0, -799.0, 0.0]), [south])
    # Rising 300 µm while passing S keeps z above 200 µm wherever y is within S's reach.
    check_segment(north, np.array([0.0, -1500.0, 300.0]), [south])
    with pytest.raises(CollisionError):
        check_segment(north, np.array([0.0, -1500.0, 200.0]), [south])
