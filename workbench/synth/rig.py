"""A synthetic platform: two microscope cameras and three manipulator frames with exact matrices.

The stage frame has its origin where the rotary axis meets the sample plane, z up (towards the
cameras), x east and y north. Both cameras look down at the origin from about 100 mm, tilted
apart about the x axis by 8-15 degrees, so their views differ mainly by a translation (t_c) and
the epipolar lines run roughly along the image columns. Each manipulator's sensor frame is a
rigid motion of the stage frame: N roughly aligned with it, S turned by 180 degrees and W by 90
degrees about z, each with a small assembly tilt and its own origin.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from recon.camera import project
from recon.io.calib import CAMERAS, FRAMES, Calibration, StageAxis

FULL_SIZE_PX = (2452, 2056)
FIELD_OF_VIEW_UM = 6000.0
WORKING_DISTANCE_UM = 100_000.0
FRAME_YAW_DEG = {"N": 0.0, "S": 180.0, "W": 90.0}


@dataclass(frozen=True)
class SyntheticRig:
    """Exact geometry of a synthetic platform."""

    image_size: tuple[int, int]  # (width, height) px
    P_stage: dict[str, np.ndarray]  # camera -> (3, 4) matrix of the stage frame
    stage_from_frame: dict[str, np.ndarray]  # frame -> (4, 4) rigid map, frame coords -> stage
    tool_offsets_um: dict[str, np.ndarray]  # frame -> (3,) grid origin -> jaw centre, own frame
    zoom: float

    def P(self, camera: str, frame: str) -> np.ndarray:
        """Camera matrix of ``camera`` for points in ``frame`` (Eq. 1)."""
        return self.P_stage[camera] @ self.stage_from_frame[frame]

    def to_frame(self, frame: str, points_stage_um: np.ndarray) -> np.ndarray:
        """Map (N, 3) stage-frame points into ``frame``."""
        T = np.linalg.inv(self.stage_from_frame[frame])
        return np.asarray(points_stage_um) @ T[:3, :3].T + T[:3, 3]

    def to_stage(self, frame: str, points_um: np.ndarray) -> np.ndarray:
        """Map (N, 3) points of ``frame`` into the stage frame."""
        T = self.stage_from_frame[frame]
        return np.asarray(points_um) @ T[:3, :3].T + T[:3, 3]

    @property
    def t_c_px(self) -> np.ndarray:
        """C1 -> C2 translation of sample-plane points, averaged over the central field, (2,)."""
        s = np.linspace(-FIELD_OF_VIEW_UM / 4, FIELD_OF_VIEW_UM / 4, 5)
        xx, yy = np.meshgrid(s, s)
        plane = np.c_[xx.ravel(), yy.ravel(), np.zeros(xx.size)]
        return (project(self.P_stage["C1"], plane) - project(self.P_stage["C2"], plane)).mean(0)

    def calibration(self) -> Calibration:
        """The exact calibration of this rig, as a calibration run would ideally write it."""
        stage_in_n = np.linalg.inv(self.stage_from_frame["N"])
        return Calibration(
            image_size=self.image_size,
            P={c: {f: self.P(c, f) for f in FRAMES} for c in CAMERAS},
            t_c_px=self.t_c_px,
            stage=StageAxis(
                frame="N",
                point_um=stage_in_n[:3, 3].copy(),
                direction=stage_in_n[:3, 2].copy(),
            ),
            tool_offsets_um={f: v.copy() for f, v in self.tool_offsets_um.items()},
            zoom=self.zoom,
        )


def random_rig(rng: np.random.Generator, *, scale: float = 1.0) -> SyntheticRig:
    """Draw a plausible platform; ``scale`` multiplies the image size at the same field of view."""
    width, height = (round(n * scale) for n in FULL_SIZE_PX)
    focal_px = WORKING_DISTANCE_UM * width / (FIELD_OF_VIEW_UM * rng.uniform(0.97, 1.03))
    separation = np.deg2rad(rng.uniform(8.0, 15.0))
    P_stage = {}
    for camera, sign in (("C1", 1.0), ("C2", -1.0)):
        tilt = sign * separation / 2
        R = (
            _rot_x(tilt)
            @ _rot_y(np.deg2rad(rng.normal(0, 0.3)))
            @ _rot_z(np.deg2rad(rng.normal(0, 0.5)))
        )
        # Camera looking down: camera x = east, camera y = south (rows grow down), z = down.
        down = np.diag([1.0, -1.0, -1.0])
        R_cam_from_stage = down @ R.T
        aim_um = np.r_[rng.normal(0, 150.0, size=2), 0.0]
        centre = aim_um + R @ np.array([0.0, 0.0, WORKING_DISTANCE_UM])
        K = np.array(
            [
                [focal_px, 0.0, (width - 1) / 2 + rng.normal(0, 5 * scale)],
                [0.0, focal_px, (height - 1) / 2 + rng.normal(0, 5 * scale)],
                [0.0, 0.0, 1.0],
            ]
        )
        P_stage[camera] = K @ np.c_[R_cam_from_stage, -R_cam_from_stage @ centre]
    stage_from_frame = {}
    tool_offsets = {}
    for frame in FRAMES:
        R = (
            _rot_z(np.deg2rad(FRAME_YAW_DEG[frame] + rng.normal(0, 1.0)))
            @ _rot_x(np.deg2rad(rng.normal(0, 0.4)))
            @ _rot_y(np.deg2rad(rng.normal(0, 0.4)))
        )
        # Sensor reading of the working point (stage origin) somewhere inside a 12 mm travel.
        reading_at_origin = rng.uniform([2000, 2000, 1000], [8000, 8000, 4000])
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = -R @ reading_at_origin
        stage_from_frame[frame] = T
        tool_offsets[frame] = np.r_[rng.normal(0, 150.0, size=2), -rng.uniform(600, 1200)]
    return SyntheticRig(
        image_size=(width, height),
        P_stage=P_stage,
        stage_from_frame=stage_from_frame,
        tool_offsets_um=tool_offsets,
        zoom=round(float(rng.uniform(1.5, 3.0)), 2),
    )


def _rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
