"""The simulated platform of one bond: emulated MCS around the dataset's geometry, a real ``Rig``.

The channel layout is the simulated rig's (docs/rig.md): 0-8 the N, S, W axes, 9-11 their
grippers, 12 the rotary stage, 13-14 the xy stage. Each manipulator's travel is set around the
sensor reading that puts its jaws on the bond (±``travel_um``), with its reference mark at its
parking position (``park_out_um`` outwards from the bond, ``park_up_um`` above it), so after the
reference search every gripper waits there; the rotary and xy stages' marks are the pose of
``truth.json``. Speeds, accelerations and settling follow stick-slip positioners (`TimeModel`);
the emulator runs on a step clock, so a run takes no real waiting and reports simulated time.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from rig.config import (
    GripperConfig,
    LinearAxisConfig,
    ManipulatorConfig,
    McsLinkConfig,
    RigConfig,
    RotaryAxisConfig,
    ZoomConfig,
)
from rig.emulate.clock import StepClock
from rig.emulate.mcs import UDEG_PER_REV, ChannelSpec, McsEmulator
from rig.emulate.serve import EmulatorServer, FaultInjector
from rig.platform import Rig
from rig.transport import TrafficLog
from workbench.simrig.world import GRIPPERS, Geometry, World

OUTWARD_N = {"N": np.array([0.0, 1.0, 0.0]), "S": np.array([0.0, -1.0, 0.0]),
             "W": np.array([-1.0, 0.0, 0.0])}  # fmt: skip
"""Direction from the bond to each gripper's parking place, frame N."""


@dataclass(frozen=True)
class TimeModel:
    """Speeds, accelerations and settling of the emulated stick-slip positioners."""

    linear_speed_um_s: float = 5000.0
    """Closed-loop speed of the manipulators' axes, µm/s."""
    linear_accel_um_s2: float = 50_000.0
    """Their acceleration, µm/s²."""
    stage_speed_um_s: float = 5000.0
    """Closed-loop speed of the xy stage, µm/s."""
    rotary_speed_rad_s: float = 1.0
    """Closed-loop speed of the rotary stage, rad/s."""
    rotary_accel_rad_s2: float = 10.0
    """Its acceleration, rad/s²."""
    settle_s: float = 0.02
    """Closed-loop settling at the end of every move, s."""
    gripper_speed: int = 20_000
    """Gripper opening speed, controller units per s (3000 units: 0.15 s)."""
    step_s: float = 0.002
    """The emulator's step clock: emulated seconds per command (a host polling a controller
    at 115200 baud gets a reply every 1-2 ms)."""


@dataclass(frozen=True)
class PlatformLayout:
    """Where the simulated grippers wait and how far they travel."""

    park_out_um: float = 2500.0
    """Parking distance of each jaw centre from the bond, outwards, µm."""
    park_up_um: float = 800.0
    """Parking height above the bond, µm."""
    safe_up_um: float = 300.0
    """Safe height above the bond for moves across it, µm."""
    travel_um: float = 8000.0
    """Half travel of each manipulator axis around its working point, µm (soft limits: 0.9x)."""
    keep_out_half_um: tuple[float, float, float] = (80.0, 80.0, 150.0)
    """Half extents of each jaw's keep-out box, µm."""
    time: TimeModel = field(default_factory=TimeModel)


def working_readings(geometry: Geometry) -> dict[str, np.ndarray]:
    """The sensor reading of each gripper that puts its jaw centre on the bond point."""
    calib = geometry.calib
    return {
        g: geometry.from_n(g, geometry.bond_point_um[None])[0] - calib.tool_offset_um(g)
        for g in GRIPPERS
    }


def parking_readings(geometry: Geometry, layout: PlatformLayout) -> dict[str, np.ndarray]:
    """The sensor reading of each gripper at its parking place."""
    calib = geometry.calib
    up = np.array([0.0, 0.0, layout.park_up_um])
    out = {}
    for g in GRIPPERS:
        jaw = geometry.bond_point_um + OUTWARD_N[g] * layout.park_out_um + up
        out[g] = geometry.from_n(g, jaw[None])[0] - calib.tool_offset_um(g)
    return out


def safe_z_reading(geometry: Geometry, layout: PlatformLayout, gripper: str, xy: np.ndarray):
    """The sensor z of ``gripper`` whose jaw is ``safe_up_um`` above the bond, at reading xy."""
    calib = geometry.calib
    # The frames are nearly level: solve z on the line through the reading xy.
    z_target = geometry.bond_point_um[2] + layout.safe_up_um
    probe = np.array([[xy[0], xy[1], 0.0], [xy[0], xy[1], 1000.0]])
    jaw_z = geometry.to_n(gripper, probe + calib.tool_offset_um(gripper))[:, 2]
    return float(1000.0 * (z_target - jaw_z[0]) / (jaw_z[1] - jaw_z[0]))


def channel_specs(geometry: Geometry, layout: PlatformLayout) -> list[ChannelSpec]:
    """The 15 emulated channels around this bond's geometry (positions in nm and µ°)."""
    tm = layout.time
    work, park = working_readings(geometry), parking_readings(geometry, layout)
    specs: list[ChannelSpec] = []
    for g in GRIPPERS:
        for k in range(3):
            lo, hi = work[g][k] - layout.travel_um, work[g][k] + layout.travel_um
            mark = round(park[g][k] * 1000)
            specs.append(
                ChannelSpec(
                    travel=(round(lo * 1000), round(hi * 1000)),
                    mark=mark,
                    power_up=mark + 1_500_000,
                    power_up_zero=1_234_567,
                    accel=tm.linear_accel_um_s2 * 1000,
                    settle_s=tm.settle_s,
                )
            )
    gripper = ChannelSpec(
        kind="gripper", travel=(0, 4095), mark=0, power_up=0, power_up_zero=0, settle=0
    )
    rotary = ChannelSpec(
        kind="rotary",
        travel=(-100 * UDEG_PER_REV, 100 * UDEG_PER_REV),
        mark=0,
        power_up=17_000_000,
        power_up_zero=5_000_000,
        accel=np.degrees(tm.rotary_accel_rad_s2) * 1e6,
        settle_s=tm.settle_s,
    )
    stage = ChannelSpec(
        travel=(-10_000_000, 10_000_000),
        mark=0,
        power_up=1_000_000,
        accel=tm.linear_accel_um_s2 * 1000,
        settle_s=tm.settle_s,
    )
    return specs + [gripper] * 3 + [rotary] + [stage] * 2


def rig_config(geometry: Geometry, layout: PlatformLayout) -> RigConfig:
    """The rig config of the simulated platform of this bond (ports replaced when opened)."""
    tm = layout.time
    work = working_readings(geometry)
    soft = 0.9 * layout.travel_um
    manipulators = {}
    for i, g in enumerate(GRIPPERS):
        axes = [
            LinearAxisConfig(
                channel=3 * i + k,
                min_um=float(work[g][k] - soft),
                max_um=float(work[g][k] + soft),
                speed_um_s=tm.linear_speed_um_s,
            )
            for k in range(3)
        ]
        T = geometry.n_from_frame[g]
        manipulators[g] = ManipulatorConfig(
            x=axes[0],
            y=axes[1],
            z=axes[2],
            gripper=GripperConfig(channel=9 + i, speed=tm.gripper_speed),
            keep_out_half_um=layout.keep_out_half_um,
            common_from_sensor=tuple(tuple(float(v) for v in row) for row in T),
        )
    stage = LinearAxisConfig(
        channel=13, min_um=-9000.0, max_um=9000.0, speed_um_s=tm.stage_speed_um_s
    )
    return RigConfig(
        # The emulator answers from a thread of this process: on a loaded host its reply can
        # lag by most of a second (0.78 s seen at load 8), which is no fault of the link.
        mcs=McsLinkConfig(port="emulated", read_timeout_s=0.05, deadline_s=2.0),
        manipulators=manipulators,
        rotary=RotaryAxisConfig(
            channel=12, min_rad=-3.3, max_rad=3.3, speed_rad_s=tm.rotary_speed_rad_s
        ),
        xy_x=stage,
        xy_y=dataclasses.replace(stage, channel=14),
        navitar=None,
        zoom=ZoomConfig(calibrated_zoom=geometry.calib.zoom),
        max_speed_um_s=max(tm.linear_speed_um_s, tm.stage_speed_um_s),
        poll_interval_s=0.0,
        # Real seconds: on the step clock a move takes as many polls as its emulated time
        # needs, which a loaded host may take minutes to send.
        move_timeout_s=300.0,
    )


class SimulatedPlatform:
    """The emulated MCS on a pty, a ``Rig`` driving it, and the world it moves.

    A context manager. ``faults`` injects reply faults; ``end_stop`` ``(channel, offset_um)``
    puts that channel's lower end stop ``offset_um`` above the reading that puts its jaws on
    the bond (an end stop inside the soft limits: a fault).
    """

    def __init__(
        self,
        geometry: Geometry,
        *,
        layout: PlatformLayout | None = None,
        traffic: TrafficLog | None = None,
        faults: FaultInjector | None = None,
        end_stop: tuple[int, float] | None = None,
        seed: int = 0,
    ) -> None:
        self.layout = PlatformLayout() if layout is None else layout
        self.geometry = geometry
        self.clock = StepClock(self.layout.time.step_s)
        specs = channel_specs(geometry, self.layout)
        if end_stop is not None:
            ch, offset_um = end_stop
            lo, hi = specs[ch].travel
            low_end = round((lo + hi) / 2 + 1000 * offset_um)  # the travel is centred on it
            specs[ch] = dataclasses.replace(specs[ch], travel=(low_end, hi))
        self.config = rig_config(geometry, self.layout)
        self.emulator = McsEmulator(specs, self.clock, seed=seed)
        self.server = EmulatorServer.on_pty(self.emulator, faults=faults)
        try:
            self.rig = Rig.open(self.config, traffic=traffic, mcs_port=self.server.url)
        except BaseException:
            self.server.stop()
            raise
        self.world = World(geometry, self.emulator)

    def close(self) -> None:
        """Close the rig's link and stop the emulator."""
        self.rig.close()
        self.server.stop()

    def __enter__(self) -> SimulatedPlatform:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
