"""MCS driver against the emulator over a real pty: references, moves, status, limits, errors."""

from __future__ import annotations

import math
import time

import pytest

from rig.emulate.clock import RealClock
from rig.emulate.mcs import McsEmulator, platform_channels
from rig.emulate.serve import EmulatorServer
from rig.errors import (
    CommandSyntaxError,
    DeviceTimeout,
    EndStopError,
    MovementLockedError,
    PositionUnknownError,
    ProtocolError,
    RangeLimitError,
    SensorError,
    SoftLimitError,
    SpeedError,
)
from rig.mcs import (
    ErrorCode,
    Gripper,
    LinearAxis,
    McsController,
    RotaryAxis,
    Status,
    error_for,
    parse_reply,
    split_udeg,
)
from rig.transport import Transport


def _axis(mcs: McsController, **kw) -> LinearAxis:
    args = {"min_um": 500.0, "max_um": 11500.0, "speed_um_s": 4000.0, "name": "N.x"}
    return LinearAxis(mcs, 0, **(args | kw))


def test_error_codes_map_to_specific_exceptions():
    assert isinstance(error_for(142, 3, ":MPA3,0,0"), EndStopError)
    assert isinstance(error_for(146, 0, ":MPA0,0,0"), MovementLockedError)
    assert isinstance(error_for(147, 0, ":MPA0,0,0"), RangeLimitError)
    assert isinstance(error_for(148, 0, ":SPL0,0,1"), PositionUnknownError)
    assert isinstance(error_for(143, 0, ":GP0"), SensorError)
    for code in range(1, 9):
        assert isinstance(error_for(code, -1, "x"), CommandSyntaxError)
    exc = error_for(148, 2, ":SPL2,0,1")
    assert (exc.code, exc.channel) == (ErrorCode.PHYSICAL_POSITION_UNKNOWN, 2)
    assert "PHYSICAL_POSITION_UNKNOWN" in str(exc)


def test_parse_reply():
    assert parse_reply(":A12,359999999,-2") == ("A", (12, 359_999_999, -2))
    assert parse_reply(":N15") == ("N", (15,))
    for bad in (":P0,", "P0,1", ":P0,1x", ":p0,1", ""):
        with pytest.raises(ProtocolError):
            parse_reply(bad)


def test_split_udeg():
    assert split_udeg(-1) == (359_999_999, -1)
    assert split_udeg(720_000_001) == (1, 2)


def test_system_commands(mcs):
    assert mcs.num_channels() == 15
    assert mcs.system_id() == 3_118_211_345
    assert mcs.sensor_mode() == 1
    assert mcs.sensor_type(0) == 1
    assert mcs.sensor_type(12) == 2


def test_move_refused_before_reference_and_nothing_sent(mcs, mcs_emulator):
    axis = _axis(mcs)
    with pytest.raises(PositionUnknownError) as info:
        axis.move_to(6000.0)
    assert info.value.code == ErrorCode.PHYSICAL_POSITION_UNKNOWN
    assert not any(c.startswith(":MPA") for c in mcs_emulator.commands)
    with pytest.raises(PositionUnknownError):
        mcs.set_position_limit(0, 0, 1000)


def test_reference_sets_speed_and_limits(mcs, mcs_emulator):
    axis = _axis(mcs)
    axis.reference()
    # The search takes 1.5 emulated seconds; the driver sees it end within a few 5 ms polls.
    assert 1.5 <= mcs_emulator.clock.now() <= 1.55
    assert mcs.physical_position_known(0)
    assert axis.position() == pytest.approx(6000.0)
    assert mcs.speed(0) == 4_000_000
    assert mcs.position_limit(0) == (500_000, 11_500_000)


@pytest.mark.parametrize("direction", [1, -1])
def test_absolute_and_relative_moves_land_within_50_nm(mcs, mcs_emulator, direction):
    lo, hi = (500.0, 11500.0) if direction == 1 else (-11500.0, -500.0)
    axis = _axis(mcs, min_um=lo, max_um=hi, direction=direction)
    axis.reference()
    truth = mcs_emulator.channels[0]
    for target in (direction * 7321.4567, direction * 5000.05):
        reached = axis.move_to(target)
        assert abs(reached - target) <= 0.05
        assert abs(direction * truth.reading() / 1000.0 - target) <= 0.05
    reached = axis.move_by(-250.0)
    assert abs(reached - (direction * 5000.05 - 250.0)) <= 0.05


def test_status_goes_through_targeting_to_stopped_or_holding(mcs, mcs_emulator):
    axis = _axis(mcs, speed_um_s=1000.0)
    axis.reference()
    axis.move_to(7000.0)
    assert axis.last_statuses == [Status.TARGETING, Status.STOPPED]
    holding = _axis(mcs, speed_um_s=2000.0, hold_ms=500)
    holding.move_to(6000.0)
    assert holding.last_statuses == [Status.TARGETING, Status.HOLDING]
    held_from = mcs_emulator.clock.now()
    polls = [mcs.status(0) for _ in range(110)]  # 110 commands of 5 ms: past the 500 ms hold
    released = held_from + 0.005 * (polls.index(Status.STOPPED) + 1)
    assert set(polls[: polls.index(Status.STOPPED)]) == {Status.HOLDING}
    assert 0.5 <= released - held_from <= 0.52


def test_soft_limit_refused_before_sending(mcs, mcs_emulator):
    axis = _axis(mcs)
    axis.reference()
    sent = len(mcs_emulator.commands)
    with pytest.raises(SoftLimitError):
        axis.move_to(11500.1)
    with pytest.raises(SoftLimitError):
        axis.move_by(-6000.0)
    assert not any(c.startswith(":MPA") for c in mcs_emulator.commands[sent:])


def test_zero_speed_is_never_sent(mcs, mcs_emulator):
    with pytest.raises(SpeedError):
        mcs.set_speed(0, 0)
    with pytest.raises(SpeedError):
        _axis(mcs, speed_um_s=0.0)
    assert not any(c.startswith(":SCLS") for c in mcs_emulator.commands)


def test_end_stop_raises_the_specific_exception(mcs, mcs_emulator):
    # Soft limits wider than the 0-12 mm mechanics, as a misconfigured rig would have them.
    axis = _axis(mcs, min_um=-1000.0, max_um=13000.0)
    axis.reference()
    with pytest.raises(EndStopError) as info:
        axis.move_to(12500.0)
    assert info.value.code == ErrorCode.END_STOP_REACHED
    assert axis.position() == pytest.approx(12000.0)
    assert mcs.status(0) == Status.STOPPED


def test_controller_range_limit_raises_the_specific_exception(mcs):
    axis = _axis(mcs)
    axis.reference()
    mcs.set_position_limit(0, 1_000_000, 9_000_000)
    with pytest.raises(RangeLimitError) as info:
        axis.move_to(11000.0)
    assert info.value.code == ErrorCode.RANGE_LIMIT_REACHED
    assert axis.position() == pytest.approx(9000.0)


def test_rotary_axis_in_radians(mcs, mcs_emulator):
    rotary = RotaryAxis(mcs, 12, min_rad=-3.3, max_rad=3.3, speed_rad_s=1.0)
    rotary.reference()
    assert rotary.position() == pytest.approx(0.0)
    for target in (-1.0, 0.31, 3.0):
        assert rotary.move_to(target) == pytest.approx(target, abs=1e-5)
    reading = mcs_emulator.channels[12].reading()
    assert math.radians(reading / 1e6) == pytest.approx(3.0, abs=1e-5)
    lo_a, lo_r, hi_a, hi_r = mcs.angle_limit(12)
    assert lo_a + lo_r * 360_000_000 == round(math.degrees(-3.3) * 1e6)
    assert hi_a + hi_r * 360_000_000 == round(math.degrees(3.3) * 1e6)


def test_gripper_opens_and_closes(mcs, mcs_emulator):
    gripper = Gripper(mcs, 9, open_value=0, closed_value=3000, speed=20000)
    gripper.close()
    assert gripper.opening() == 3000
    gripper.open()
    assert gripper.opening() == 0
    assert mcs_emulator.channels[9].status == 0


def test_keep_alive_stops_all_axes_and_locks(mcs, mcs_emulator):
    axis = _axis(mcs, speed_um_s=250.0)
    axis.reference()
    mcs.set_keep_alive(200)
    mcs.move_position_absolute(0, 11_000_000, 0)
    time.sleep(0.5)
    moved_to = mcs_emulator.channels[0].reading()
    assert moved_to < 6_500_000
    assert mcs.status(0) == Status.LOCKED
    with pytest.raises(MovementLockedError):
        mcs.move_position_absolute(0, 7_000_000, 0)
    assert mcs_emulator.channels[0].reading() == moved_to
    mcs.reset()
    assert mcs.status(0) == Status.STOPPED
    assert not mcs.physical_position_known(0)


@pytest.mark.parametrize(("kind", "error"), [("mute", DeviceTimeout), ("garble", ProtocolError)])
def test_silent_or_garbage_device_raises_within_deadline_and_stop_all_stops(kind, error):
    emulator = McsEmulator(platform_channels(), RealClock())
    server = EmulatorServer.on_pty(emulator)
    transport = Transport(server.url, read_timeout_s=0.02, deadline_s=0.15)
    mcs = McsController(transport, poll_interval_s=0.002)
    try:
        mcs.set_speed(0, 500_000)
        mcs.set_speed(3, 500_000)
        mcs.move_position_absolute(0, 9_000_000, 0)
        mcs.move_position_absolute(3, 9_000_000, 0)
        setattr(server, kind, True)
        start = time.monotonic()
        with pytest.raises(error):
            mcs.position_nm(0)
        assert time.monotonic() - start < 0.15 + 0.25
        assert emulator.channels[0].status == emulator.channels[3].status == 4
        assert mcs.stop_all(range(15)) == list(range(15))  # no stop acknowledged ...
        time.sleep(0.05)
        assert all(ch.status == 0 for ch in emulator.channels)  # ... yet every axis stopped
        stopped_at = emulator.channels[0].reading()
        time.sleep(0.1)
        assert emulator.channels[0].reading() == stopped_at
    finally:
        transport.close()
        server.stop()
