"""Contact model of the simulated grippers: which fibre the closing jaws hold, and how well.

A gripper's jaws are two plates facing each other across a gap along the *closing axis*; a
fibre is gripped where it passes between them, across the plates along the *fibre axis* (the
jaw normal of the issue: the direction a fibre must run to lie flat between the plates). In
frame N after the alignment turn the primary fibre runs along y and the secondary along x, so
the N and S jaws close along x with fibre axis y, the west jaws close along y with fibre axis x.

When a gripper closes, a fibre is *between the jaws* if some point of it lies within half the
jaw gap of the jaw centre along the closing axis, within half the jaw length along the fibre
axis and within half the jaw height vertically. It is *held* if moreover its direction there is
within ``max_misalign_deg`` of the fibre axis and its off-centre distance along the closing axis
is at most ``max_offcentre_um``. Every other fibre between the same jaws is pinched too
(``pinched``): damaged, and holding it spoils the test. A hold later slips under load with
probability ``slip_p0 + slip_misalign (θ/θmax)² + slip_offcentre (e/emax)²`` (θ misalignment,
e off-centre distance), drawn from the run's seeded generator: the failure the paper saw.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FIBRE_AXIS_N = {"N": np.array([0.0, 1.0, 0.0]), "S": np.array([0.0, 1.0, 0.0]),
                "W": np.array([1.0, 0.0, 0.0])}  # fmt: skip
"""Fibre axis of each gripper's jaws in frame N (the closing axis is its horizontal normal)."""


@dataclass(frozen=True)
class ContactParams:
    """Jaw geometry and grip tolerances of the simulated grippers."""

    jaw_gap_um: float = 60.0
    """Gap between the open jaws along the closing axis, µm."""
    jaw_length_um: float = 200.0
    """Extent of the jaw faces along the fibre axis, µm (the paper's l_grasp)."""
    jaw_height_um: float = 60.0
    """Extent of the jaw faces vertically, µm."""
    max_offcentre_um: float = 25.0
    """Largest off-centre distance of a held fibre along the closing axis, µm."""
    max_misalign_deg: float = 35.0
    """Largest angle between a held fibre and the fibre axis, degrees."""
    slip_p0: float = 0.01
    """Probability of a slip of a perfect grip."""
    slip_misalign: float = 0.15
    """Slip probability added at the largest misalignment."""
    slip_offcentre: float = 0.25
    """Slip probability added at the largest off-centre distance."""

    def jaw_tolerance_deg(self) -> float:
        """The misalignment adding as much slip probability as a perfect grip has, degrees.

        ``slip_misalign (θ/θmax)² = slip_p0``: beyond it misalignment is the larger cause of
        slipping (at it a grip slips twice as often as a perfect one). The rig run's planning
        takes it as the simulated gripper's tolerance (docs/runs.md).
        """
        if self.slip_misalign <= 0.0:
            return 90.0
        return float(min(self.max_misalign_deg * np.sqrt(self.slip_p0 / self.slip_misalign), 90.0))


@dataclass(frozen=True)
class Grip:
    """What one gripper's closing did."""

    gripper: str
    held: str | None  # the fibre held, if any
    pinched: tuple[str, ...]  # other fibres between the jaws (damaged)
    offcentre_um: float  # of the held fibre (NaN if none)
    misalign_deg: float  # of the held fibre (NaN if none)
    slip_probability: float  # of the held fibre under load (1 if none held)


def close_jaws(
    gripper: str,
    centre_um: np.ndarray,
    fibers_um: dict[str, np.ndarray],
    params: ContactParams,
    *,
    closed: bool = True,
) -> Grip:
    """Which fibre the jaws of ``gripper`` at ``centre_um`` (frame N) hold when they close."""
    f_axis = FIBRE_AXIS_N[gripper]
    c_axis = np.cross([0.0, 0.0, 1.0], f_axis)
    inside: list[tuple[float, str, float, float]] = []
    for name, line in fibers_um.items():
        rel = np.asarray(line) - centre_um
        across, along, up = rel @ c_axis, rel @ f_axis, rel[:, 2]
        between = (
            (np.abs(across) <= params.jaw_gap_um / 2)
            & (np.abs(along) <= params.jaw_length_um / 2)
            & (np.abs(up) <= params.jaw_height_um / 2)
        )
        if not closed or not between.any():
            continue
        idx = np.flatnonzero(between)
        k = idx[np.argmin(np.abs(along[idx]))]  # the fibre's point nearest the jaw middle
        tangent = line[min(k + 2, len(line) - 1)] - line[max(k - 2, 0)]
        tangent_xy = tangent[:2] / max(np.linalg.norm(tangent[:2]), 1e-12)
        misalign = float(np.degrees(np.arccos(min(abs(tangent_xy @ f_axis[:2]), 1.0))))
        inside.append((float(abs(across[k])), name, misalign, float(abs(across[k]))))
    inside.sort()
    held = None
    offcentre = misalign = float("nan")
    for _, name, angle, off in inside:
        if angle <= params.max_misalign_deg and off <= params.max_offcentre_um:
            held, offcentre, misalign = name, off, angle
            break
    pinched = tuple(sorted(name for _, name, _, _ in inside if name != held))
    p_slip = 1.0
    if held is not None:
        p_slip = min(
            1.0,
            params.slip_p0
            + params.slip_misalign * (misalign / params.max_misalign_deg) ** 2
            + params.slip_offcentre * (offcentre / params.max_offcentre_um) ** 2,
        )
    return Grip(gripper, held, pinched, offcentre, misalign, p_slip)
