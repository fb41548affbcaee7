"""The assembled rig on the simulated platform: a full rehearsal, collisions, stop-all guard."""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import pytest

from rig.config import load_rig_config
from rig.errors import (
    BadTargetError,
    CollisionError,
    DeviceTimeout,
    RigConfigError,
    SoftLimitError,
    ZoomMismatchError,
)
from rig.mcs import Status
from rig.sim import SIMULATED_CONFIG, SimulatedRig


@pytest.fixture(scope="module")
def sim():
    with SimulatedRig() as sim:
        sim.rig.initialise()
        yield sim


def test_initialise_references_every_axis(sim):
    rig = sim.rig
    for axis in [*rig.linear_axes(), rig.rotary]:
        assert rig.mcs.physical_position_known(axis.channel)
    assert rig.mcs.position_limit(0) == (200_000, 11_800_000)
    assert sim.navitar_emulator.motors[1].p == 0


def test_rehearsal_moves_grippers_stages_and_zoom(sim):
    rig = sim.rig
    targets = {
        "N": (6200.0, 6100.0, 5800.0),
        "S": (5900.0, 6050.0, 5900.0),
        "W": (6100.0, 5950.0, 6000.0),
    }
    for name, target in targets.items():
        reached = rig.move_manipulator(name, target)
        assert np.abs(reached - target).max() <= 0.05
    rig.close_grippers()
    assert [sim.mcs_emulator.channels[c].p for c in (9, 10, 11)] == [3000.0] * 3
    rig.open_grippers(["W"])
    assert sim.mcs_emulator.channels[11].p == 0.0
    assert rig.rotate_stage(0.31) == pytest.approx(0.31, abs=1e-5)
    assert rig.turn_stage_by(-0.11) == pytest.approx(0.20, abs=1e-5)
    assert rig.turn_stage_by(0.11) == pytest.approx(0.31, abs=1e-5)
    assert math.radians(sim.mcs_emulator.channels[12].reading() / 1e6) == pytest.approx(0.31, 1e-5)
    assert rig.move_xy(5000.0, 7000.0) == pytest.approx((5000.0, 7000.0), abs=0.05)
    assert rig.zoom_to(2.0) == pytest.approx(2.0, abs=1e-3)
    assert rig.check_calibration_zoom(2.0) == pytest.approx(2.0, abs=1e-3)
    with pytest.raises(ZoomMismatchError):
        rig.check_calibration_zoom(3.0)
    rig.open_grippers()


def test_axis_by_axis_order(sim):
    rig = sim.rig
    start = len(sim.mcs_emulator.commands)
    rig.move_manipulator("N", (6000.0, 6000.0, 6000.0), order="zyx")
    moves = [c.split(",")[0] for c in sim.mcs_emulator.commands[start:] if c.startswith(":MPA")]
    assert moves == [":MPA2", ":MPA1", ":MPA0"]


def test_collision_is_refused_before_the_move(sim):
    rig = sim.rig
    rig.move_manipulator("N", (6000.0, 6000.0, 6000.0))
    rig.move_manipulator("S", (6000.0, 6000.0, 6000.0))
    start = len(sim.mcs_emulator.commands)
    # N's y reading 1500 µm puts its jaws at stage y = -2000 µm, 500 µm from S's: boxes overlap.
    with pytest.raises(CollisionError, match="S"):
        rig.move_axis("N", "y", 1500.0)
    assert not any(c.startswith(":MPA") for c in sim.mcs_emulator.commands[start:])
    # Lifting N by 1 mm first clears S's box, and the same y move is allowed.
    rig.move_axis("N", "z", 7000.0)
    assert rig.move_axis("N", "y", 1500.0) == pytest.approx(1500.0, abs=0.05)
    rig.move_manipulator("N", (6000.0, 6000.0, 6000.0), order="yzx")


def test_soft_limit_refusal_stops_all(sim):
    rig = sim.rig
    rig.mcs.move_position_absolute(13, 10_000_000, 0)
    with pytest.raises(SoftLimitError):
        rig.move_axis("W", "x", 11900.0)
    assert all(ch.status in (0, 3) for ch in sim.mcs_emulator.channels)
    assert sim.mcs_emulator.channels[13].reading() < 10_000_000


def test_ctrl_c_inside_the_guard_stops_all(sim):
    rig = sim.rig
    rig.mcs.move_position_absolute(14, 10_000_000, 0)
    assert rig.mcs.status(14) == Status.TARGETING
    with pytest.raises(KeyboardInterrupt), rig.guard():
        raise KeyboardInterrupt
    assert all(ch.status in (0, 3) for ch in sim.mcs_emulator.channels)


def test_silent_controller_times_out_and_leaves_all_axes_stopped():
    config = load_rig_config(SIMULATED_CONFIG)
    fast = dataclasses.replace(config.mcs, deadline_s=0.3, read_timeout_s=0.02)
    with SimulatedRig(dataclasses.replace(config, mcs=fast)) as sim:
        rig = sim.rig
        rig.initialise()
        rig.mcs.move_position_absolute(13, 10_000_000, 0)
        sim.mcs_server.mute = True
        with pytest.raises(DeviceTimeout):
            rig.move_axis("N", "x", 9000.0)
        # How fast the stops go out: tests/rig/test_stop_all.py.
        assert any(x.endswith("15 of 15 unanswered") for x in rig.mcs.transport.traffic.lines)
        time.sleep(0.05)
        assert all(ch.status == 0 for ch in sim.mcs_emulator.channels)


def test_keep_alive_is_fed_while_the_rig_is_open():
    # The keep-alive supervises the link in real time: 1.5 s leaves a loaded host room.
    config = dataclasses.replace(load_rig_config(SIMULATED_CONFIG), keep_alive_ms=1500)
    with SimulatedRig(config) as sim:
        sim.rig.initialise()
        assert sim.mcs_emulator.keep_alive_ms == 1500
        time.sleep(3.0)  # 2 keep-alive periods with no command from the caller
        assert not sim.mcs_emulator.locked
        assert sim.rig.mcs.status(0) == Status.STOPPED
        sim.rig.close()
        assert sim.mcs_emulator.keep_alive_ms == 0


def test_a_nan_target_is_a_bad_target_and_nothing_moves(sim):
    rig = sim.rig
    start = len(sim.mcs_emulator.commands)
    with pytest.raises(BadTargetError, match="not a number"):
        rig.move_axis("N", "x", math.nan)
    with pytest.raises(BadTargetError):
        rig.move_manipulator("S", (6000.0, math.inf, 6000.0))
    with pytest.raises(BadTargetError):
        rig.rotate_stage(math.nan)
    assert not any(c.startswith((":MPA", ":MAA")) for c in sim.mcs_emulator.commands[start:])


def test_a_controller_with_fewer_channels_than_configured_is_refused():
    config = load_rig_config(SIMULATED_CONFIG)
    bigger = dataclasses.replace(config, mcs=dataclasses.replace(config.mcs, channels=16))
    with SimulatedRig(bigger) as sim, pytest.raises(RigConfigError, match="mcs.channels"):
        sim.rig.initialise()


def test_several_axes_move_at_once_after_the_region_check(sim):
    rig = sim.rig
    rig.move_manipulator("N", (6000.0, 6000.0, 6000.0))
    rig.move_manipulator("S", (6000.0, 6000.0, 6000.0))
    start = len(sim.mcs_emulator.commands)
    reached = rig.move_axes_together("N", {"x": 6300.0, "y": 6200.0})
    assert np.abs(reached - (6300.0, 6200.0, 6000.0)).max() <= 0.05
    sent = [c.split(",")[0] for c in sim.mcs_emulator.commands[start:] if c.startswith(":MPA")]
    first_poll = next(
        i for i, c in enumerate(sim.mcs_emulator.commands[start:]) if c.startswith(":GS")
    )
    assert sent == [":MPA0", ":MPA1"]
    # Both moves were commanded before the first status poll: they ran together.
    assert all(
        i < first_poll
        for i, c in enumerate(sim.mcs_emulator.commands[start:])
        if c.startswith(":MPA")
    )
    # The region N would sweep to reach y 1500 holds S's box: refused before anything moves.
    start = len(sim.mcs_emulator.commands)
    with pytest.raises(CollisionError, match="S"):
        rig.move_axes_together("N", {"x": 6000.0, "y": 1500.0})
    assert not any(c.startswith(":MPA") for c in sim.mcs_emulator.commands[start:])
    rig.move_manipulator("N", (6000.0, 6000.0, 6000.0))
