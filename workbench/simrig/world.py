"""The simulated world: a bond's true fibres, the sample pose and the grippers' jaw centres.

Everything is in frame N of the dataset's ``calib.json`` (µm). The sample starts at the pose of
``truth.json`` (the stereo pair's: no shift, no turn). The MCS emulator's axes move the world:
the xy stage's displacement s (frame N's x and y) and the rotary stage's turn R about the
calibrated axis carry a sample point X to R(X + s) (FORMATS.md, ``stage_move``); a gripper's jaw
centre is its sensor position plus its tool offset, mapped from its frame into N. The maps
between frames are fitted to the calibration's own transfer through the cameras (Eqs. 10-11),
so a dataset made by other tools runs as it is.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grasp.align import apply_stage_move
from grasp.transfer import stage_axis_um, transfer_points
from recon.io.calib import Calibration
from recon.io.truth import Truth
from rig.emulate.mcs import McsEmulator

GRIPPERS = ("N", "S", "W")
LINEAR_CHANNELS = {"N": (0, 1, 2), "S": (3, 4, 5), "W": (6, 7, 8)}
GRIPPER_CHANNEL = {"N": 9, "S": 10, "W": 11}
ROTARY_CHANNEL = 12
XY_CHANNELS = (13, 14)


@dataclass(frozen=True)
class Geometry:
    """What stays fixed through a run: the bond at its start pose and the platform's frames."""

    calib: Calibration  # the true calibration (the dataset's calib.json)
    fibers_um: dict[str, np.ndarray]  # name -> (N, 3) true centreline, frame N, start pose
    widths_um: dict[str, float]
    bond_point_um: np.ndarray  # (3,) frame N, start pose
    axis_point_um: np.ndarray  # (3,) rotary axis, frame N
    axis_dir: np.ndarray  # (3,) unit, counter-clockwise positive seen from above
    n_from_frame: dict[str, np.ndarray]  # gripper frame -> (3, 4) rigid map into frame N

    def to_n(self, frame: str, points_um: np.ndarray) -> np.ndarray:
        """Map (K, 3) points of a gripper frame into frame N."""
        T = self.n_from_frame[frame]
        return np.asarray(points_um, float).reshape(-1, 3) @ T[:, :3].T + T[:, 3]

    def from_n(self, frame: str, points_um: np.ndarray) -> np.ndarray:
        """Map (K, 3) frame-N points into a gripper frame."""
        T = self.n_from_frame[frame]
        return (np.asarray(points_um, float).reshape(-1, 3) - T[:, 3]) @ T[:, :3]


def geometry_from(calib: Calibration, truth: Truth) -> Geometry:
    """The world's fixed geometry from a dataset's calibration and one bond's truth."""
    if calib.stage is None:
        raise ValueError("a simulated run needs the calibration's stage axis")
    to_n = (lambda p: p) if truth.frame == "N" else (
        lambda p: transfer_points(calib, p, truth.frame, "N")
    )  # fmt: skip
    fibers = {name: to_n(f.centerline_um) for name, f in truth.fibers.items()}
    bond_point = to_n(truth.bond_point_um[None])[0]
    point, direction = stage_axis_um(calib, "N")
    maps = {f: _fit_rigid(calib, f, bond_point) for f in calib.frames}
    return Geometry(
        calib=calib,
        fibers_um=fibers,
        widths_um={name: f.width_um for name, f in truth.fibers.items()},
        bond_point_um=bond_point,
        axis_point_um=point,
        axis_dir=direction,
        n_from_frame=maps,
    )


def _fit_rigid(calib: Calibration, frame: str, centre_n: np.ndarray) -> np.ndarray:
    """Rigid (3, 4) map frame -> N fitted (Kabsch) to the camera transfer of nearby points."""
    grid = np.stack(np.meshgrid(*[np.linspace(-3000.0, 3000.0, 4)] * 3), -1).reshape(-1, 3)
    pts_n = centre_n + grid
    pts_f = pts_n if frame == "N" else transfer_points(calib, pts_n, "N", frame)
    a, b = pts_f - pts_f.mean(0), pts_n - pts_n.mean(0)
    u, _, vt = np.linalg.svd(a.T @ b)
    d = np.sign(np.linalg.det(vt.T @ u.T))
    R = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    t = pts_n.mean(0) - R @ pts_f.mean(0)
    return np.c_[R, t]


class World:
    """The world as the MCS emulator's axes have moved it (read from the emulator's truth)."""

    def __init__(self, geometry: Geometry, emulator: McsEmulator) -> None:
        self.geometry = geometry
        self.emulator = emulator
        self.jammed: set[str] = set()
        """Grippers whose jaws do not close whatever the controller reports (a fault)."""
        self.sensor_error_um: dict[str, np.ndarray] = {g: np.zeros(3) for g in GRIPPERS}
        """Per gripper (3,) µm: how far its axes' readings are from the mechanics (reading
        minus true position), constant through a run (`SensorNoise`)."""
        self._origin: tuple[np.ndarray, float] | None = None

    def set_origin(self) -> None:
        """Take the stages' present physical positions as the pose of ``truth.json``."""
        self._origin = (self._xy_um(), self._rotary_rad())

    def sample_pose(self) -> tuple[np.ndarray, float]:
        """The xy shift (2,) µm in frame N and the turn (rad) since the origin."""
        if self._origin is None:
            raise RuntimeError("set_origin() first: the stages have no start pose yet")
        xy0, a0 = self._origin
        return self._xy_um() - xy0, self._rotary_rad() - a0

    def move(self, points_um: np.ndarray) -> np.ndarray:
        """Where the present pose carries (K, 3) start-pose sample points, frame N."""
        shift, turn = self.sample_pose()
        g = self.geometry
        return apply_stage_move(points_um, shift, turn, g.axis_point_um, g.axis_dir)

    def fibers_now(self) -> dict[str, np.ndarray]:
        """The true centrelines at the present pose, frame N."""
        return {name: self.move(c) for name, c in self.geometry.fibers_um.items()}

    def sensor_um(self, gripper: str) -> np.ndarray:
        """The gripper's position in its own frame as its sensors measure it, µm.

        The emulator's closed loop holds the sensor reading (in physical units, before the
        controller's zero); the mechanics are off from it by ``sensor_error_um``.
        """
        return np.array([self.emulator.channels[c].p / 1000.0 for c in LINEAR_CHANNELS[gripper]])

    def jaw_centre_um(self, gripper: str) -> np.ndarray:
        """The gripper's closed-jaw centre in frame N (true position plus tool offset)."""
        g = self.geometry
        true_um = self.sensor_um(gripper) - self.sensor_error_um[gripper]
        return g.to_n(gripper, true_um + g.calib.tool_offset_um(gripper))[0]

    def gripper_closed(self, gripper: str, closed_value: int) -> bool:
        """Whether the gripper's jaws are closed (its channel at the closing value, not jammed)."""
        opening = self.emulator.channels[GRIPPER_CHANNEL[gripper]].p
        return gripper not in self.jammed and opening >= 0.95 * closed_value

    def _xy_um(self) -> np.ndarray:
        return np.array([self.emulator.channels[c].p / 1000.0 for c in XY_CHANNELS])

    def _rotary_rad(self) -> float:
        return float(np.deg2rad(self.emulator.channels[ROTARY_CHANNEL].p / 1e6))
