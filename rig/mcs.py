"""SmarAct MCS (first generation) ASCII driver: controller commands, typed axes and grippers.

Synchronous mode (``SCM0``): every command gets exactly one reply line; movements are
acknowledged with ``:E<ch>,0`` at once and the driver polls ``GS`` until the channel is stopped
or holding. The protocol table, its sources and its uncertain points: docs/rig-protocol.md.
"""

from __future__ import annotations

import logging
import math
import re
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable
from enum import IntEnum

from rig.errors import (
    BadTargetError,
    CommandSyntaxError,
    DeviceError,
    DeviceTimeout,
    EndStopError,
    MovementLockedError,
    PositionUnknownError,
    ProtocolError,
    RangeLimitError,
    ReferenceNotFoundError,
    RigError,
    SensorError,
    SoftLimitError,
    SpeedError,
)
from rig.transport import Transport

_log = logging.getLogger("fiberbond.rig.mcs")

SYSTEM = -1
UDEG_PER_REV = 360_000_000
HOLD_FOREVER_MS = 60_000
MAX_SPEED = 100_000_000
_REPLY = re.compile(r"^:([A-Z]+)(-?\d+(?:,-?\d+)*)?$")


class ErrorCode(IntEnum):
    """MCS error codes, as answered in ``:E<channel>,<code>`` (0 acknowledges)."""

    NONE = 0
    """No error: the command was accepted."""
    SYNTAX = 1
    """The command could not be parsed (garbage, missing ``:``)."""
    INVALID_COMMAND = 2
    """The command name is not known."""
    OVERFLOW = 3
    """A parameter is too large to be processed."""
    PARSE = 4
    """A parameter could not be parsed."""
    TOO_FEW_PARAMETERS = 5
    """The command needs more parameters."""
    TOO_MANY_PARAMETERS = 6
    """The command was given too many parameters."""
    INVALID_PARAMETER = 7
    """A parameter (or the channel index) is outside its valid range."""
    WRONG_MODE = 8
    """The command is not available in the current communication mode."""
    NO_SENSOR_PRESENT = 129
    """The command needs a sensor but the positioner has none."""
    SENSOR_DISABLED = 140
    """The command needs a sensor but sensors are disabled (``SSE``)."""
    COMMAND_OVERRIDDEN = 141
    """A movement was interrupted by the hand control module (asynchronous mode)."""
    END_STOP_REACHED = 142
    """A mechanical end stop stopped the positioner short of its target."""
    WRONG_SENSOR_TYPE = 143
    """The command does not match the sensor type (e.g. ``GP`` on a rotary channel)."""
    REFERENCE_NOT_FOUND = 144
    """The reference mark search was aborted."""
    WRONG_END_EFFECTOR_TYPE = 145
    """The command does not match the end effector type of the channel."""
    MOVEMENT_LOCKED = 146
    """A movement command while the system is locked."""
    RANGE_LIMIT_REACHED = 147
    """The positioner stopped at the range limit set with ``SPL``/``SAL``."""
    PHYSICAL_POSITION_UNKNOWN = 148
    """A range limit (or a safe move) needs a known physical position: find the reference."""
    COMMAND_NOT_PROCESSABLE = 150
    """The channel is in a state where the command cannot be processed."""


class Status(IntEnum):
    """Channel status as answered by ``GS`` (``:S<channel>,<status>``); 8: a gripper moving."""

    STOPPED = 0
    STEPPING = 1
    SCANNING = 2
    HOLDING = 3
    TARGETING = 4
    MOVE_DELAY = 5
    CALIBRATING = 6
    FINDING_REFERENCE = 7
    OPENING = 8
    LOCKED = 9


_EXCEPTION_BY_CODE: dict[int, type[DeviceError]] = {
    **{c: CommandSyntaxError for c in range(1, 9)},
    129: SensorError,
    140: SensorError,
    143: SensorError,
    142: EndStopError,
    144: ReferenceNotFoundError,
    146: MovementLockedError,
    147: RangeLimitError,
    148: PositionUnknownError,
}


def error_for(code: int, channel: int, command: str) -> DeviceError:
    """Return the specific exception for MCS error ``code`` answered to ``command``."""
    try:
        name = ErrorCode(code).name
    except ValueError:
        name = "UNKNOWN"
    cls = _EXCEPTION_BY_CODE.get(code, DeviceError)
    return cls(code, channel, f"MCS channel {channel}: error {code} ({name}) on {command!r}")


def parse_reply(line: str) -> tuple[str, tuple[int, ...]]:
    """Split an MCS reply ``:<NAME><v1>,<v2>...`` into its name and integer values."""
    match = _REPLY.match(line)
    if match is None:
        raise ProtocolError(f"MCS: malformed reply {line!r}")
    values = match.group(2)
    return match.group(1), tuple(int(v) for v in values.split(",")) if values else ()


class McsController:
    """The MCS control unit on one transport: one method per ASCII command.

    Parameters
    ----------
    transport
        The link (its deadline bounds every command). A bare LF is sent on it first.
    poll_interval_s
        Pause between ``GS`` polls while waiting for a channel, seconds.
    """

    def __init__(self, transport: Transport, *, poll_interval_s: float = 0.01) -> None:
        self.transport = transport
        self.poll_interval_s = poll_interval_s
        # End whatever half line an earlier client left in the controller's input buffer.
        transport.clear_line(b"\n")

    def command(
        self,
        text: str,
        *,
        expect: str = "E",
        channel: int = SYSTEM,
        n: int = 0,
        urgent: bool = False,
    ) -> tuple[int, ...]:
        """Send ``:<text>`` and return the reply's values after the channel.

        ``expect`` is the reply name (``E`` for a plain acknowledgement); an ``:E`` reply with a
        non-zero code raises its specific exception; a reply for another channel, of another
        name or with another number of values raises ``ProtocolError``. ``urgent`` skips the
        transport's drain after a failed exchange (see ``Transport.exchange_line``).
        """
        line = ":" + text
        try:
            name, values = parse_reply(self.transport.exchange_line(line, urgent=urgent))
        except ProtocolError:
            self.transport.mark_troubled()
            raise
        if name == "E":
            if len(values) != 2:
                raise ProtocolError(f"MCS: malformed error reply {values!r} to {line!r}")
            if values[1] != 0:
                raise error_for(values[1], values[0], line)
            if values[0] != channel:
                raise ProtocolError(f"MCS: acknowledgement for channel {values[0]} to {line!r}")
            if expect != "E":
                raise ProtocolError(f"MCS: acknowledgement instead of :{expect} to {line!r}")
            return ()
        if name != expect:
            raise ProtocolError(f"MCS: reply :{name} instead of :{expect} to {line!r}")
        if channel != SYSTEM:
            if not values or values[0] != channel:
                raise ProtocolError(f"MCS: reply {values!r} for another channel to {line!r}")
            values = values[1:]
        if len(values) != n:
            raise ProtocolError(f"MCS: expected {n} values in reply to {line!r}, got {values!r}")
        return values

    def num_channels(self) -> int:
        """``GNC``: number of channels of the system."""
        return self.command("GNC", expect="N", n=1)[0]

    def system_id(self) -> int:
        """``GSI``: the system's identifier."""
        return self.command("GSI", expect="ID", n=1)[0]

    def set_synchronous(self) -> None:
        """``SCM0``: synchronous communication mode (the only mode this driver speaks)."""
        self.command("SCM0")

    def reset(self) -> None:
        """``R``: reset the system as at power-up (positions become unknown)."""
        self.command("R")

    def set_keep_alive(self, timeout_ms: int) -> None:
        """``K``: stop all positioners if no command arrives for ``timeout_ms`` (0 disarms)."""
        self.command(f"K{int(timeout_ms)}")

    def set_sensor_mode(self, mode: int) -> None:
        """``SSE``: sensors 0 disabled, 1 enabled, 2 power save."""
        self.command(f"SSE{int(mode)}")

    def sensor_mode(self) -> int:
        """``GSE``: the sensor mode."""
        return self.command("GSE", expect="SE", n=1)[0]

    def sensor_type(self, ch: int) -> int:
        """``GST``: the sensor type code of channel ``ch``."""
        return self.command(f"GST{ch}", expect="ST", channel=ch, n=1)[0]

    def calibrate_sensor(self, ch: int) -> None:
        """``CS``: start the sensor calibration of channel ``ch`` (status 6 while it runs)."""
        self.command(f"CS{ch}", channel=ch)

    def find_reference(self, ch: int, direction: int, hold_ms: int, autozero: bool) -> None:
        """``FRM``: start the reference mark search (status 7 while it runs)."""
        self.command(f"FRM{ch},{direction},{hold_ms},{int(autozero)}", channel=ch)

    def physical_position_known(self, ch: int) -> bool:
        """``GPPK``: whether the channel knows its physical position."""
        return self.command(f"GPPK{ch}", expect="PPK", channel=ch, n=1)[0] == 1

    def set_position(self, ch: int, position_nm: int) -> None:
        """``SP``: define the current position of a linear channel as ``position_nm``."""
        self.command(f"SP{ch},{position_nm}", channel=ch)

    def move_position_absolute(self, ch: int, position_nm: int, hold_ms: int) -> None:
        """``MPA``: closed-loop move to ``position_nm``, then hold for ``hold_ms``."""
        self.command(f"MPA{ch},{position_nm},{hold_ms}", channel=ch)

    def move_position_relative(self, ch: int, delta_nm: int, hold_ms: int) -> None:
        """``MPR``: closed-loop move by ``delta_nm``, then hold for ``hold_ms``."""
        self.command(f"MPR{ch},{delta_nm},{hold_ms}", channel=ch)

    def position_nm(self, ch: int) -> int:
        """``GP``: position of a linear channel, nm."""
        return self.command(f"GP{ch}", expect="P", channel=ch, n=1)[0]

    def move_angle_absolute(self, ch: int, angle_udeg: int, revolution: int, hold_ms: int) -> None:
        """``MAA``: closed-loop move to ``angle_udeg`` (0 to 359999999) in ``revolution``."""
        self.command(f"MAA{ch},{angle_udeg},{revolution},{hold_ms}", channel=ch)

    def move_angle_relative(self, ch: int, angle_udeg: int, revolution: int, hold_ms: int) -> None:
        """``MAR``: closed-loop move by ``angle_udeg`` and ``revolution``."""
        self.command(f"MAR{ch},{angle_udeg},{revolution},{hold_ms}", channel=ch)

    def angle(self, ch: int) -> tuple[int, int]:
        """``GA``: angle (micro-degrees, 0 to 359999999) and revolution of a rotary channel."""
        angle, rev = self.command(f"GA{ch}", expect="A", channel=ch, n=2)
        return angle, rev

    def stop(self, ch: int) -> None:
        """``S``: stop channel ``ch`` (sent at once, even right after a failed exchange)."""
        self.command(f"S{ch}", channel=ch, urgent=True)

    def status(self, ch: int) -> Status:
        """``GS``: the channel's movement status."""
        code = self.command(f"GS{ch}", expect="S", channel=ch, n=1)[0]
        try:
            return Status(code)
        except ValueError:
            raise ProtocolError(f"MCS: unknown status {code} of channel {ch}") from None

    def set_speed(self, ch: int, speed: int) -> None:
        """``SCLS``: closed-loop speed (nm/s or micro-degrees/s); 0 (unlimited) is refused."""
        if not 0 < speed <= MAX_SPEED:
            raise SpeedError(f"MCS channel {ch}: speed {speed} outside 1..{MAX_SPEED}")
        self.command(f"SCLS{ch},{speed}", channel=ch)

    def speed(self, ch: int) -> int:
        """``GCLS``: the closed-loop speed (0 means unlimited)."""
        return self.command(f"GCLS{ch}", expect="CLS", channel=ch, n=1)[0]

    def set_position_limit(self, ch: int, min_nm: int, max_nm: int) -> None:
        """``SPL``: travel range limit of a linear channel (needs a known physical position)."""
        self.command(f"SPL{ch},{min_nm},{max_nm}", channel=ch)

    def position_limit(self, ch: int) -> tuple[int, int]:
        """``GPL``: travel range limit of a linear channel (0, 0 when none)."""
        lo, hi = self.command(f"GPL{ch}", expect="PL", channel=ch, n=2)
        return lo, hi

    def set_angle_limit(self, ch: int, lo: tuple[int, int], hi: tuple[int, int]) -> None:
        """``SAL``: range limit of a rotary channel as (angle, revolution) pairs."""
        self.command(f"SAL{ch},{lo[0]},{lo[1]},{hi[0]},{hi[1]}", channel=ch)

    def angle_limit(self, ch: int) -> tuple[int, int, int, int]:
        """``GAL``: range limit of a rotary channel (min angle, rev, max angle, rev)."""
        a, b, c, d = self.command(f"GAL{ch}", expect="AL", channel=ch, n=4)
        return a, b, c, d

    def move_gripper_opening(self, ch: int, opening: int, speed: int) -> None:
        """``MGOA``: drive an end-effector (gripper) channel to ``opening`` at ``speed``."""
        self.command(f"MGOA{ch},{opening},{speed}", channel=ch)

    def gripper_opening(self, ch: int) -> int:
        """``GGO``: the gripper channel's opening value."""
        return self.command(f"GGO{ch}", expect="GO", channel=ch, n=1)[0]

    def wait_stopped(
        self, ch: int, timeout_s: float, *, on_poll: Callable[[], None] | None = None
    ) -> list[Status]:
        """Poll ``GS`` until channel ``ch`` is stopped or holding; return the statuses seen.

        ``on_poll`` runs after every poll (to sample a sensor while the channel moves). Raises
        ``MovementLockedError`` on status 9 and ``DeviceTimeout`` (after stopping the channel)
        when the channel still moves after ``timeout_s``.
        """
        deadline = time.monotonic() + timeout_s
        seen: list[Status] = []
        while True:
            status = self.status(ch)
            if on_poll is not None:
                on_poll()
            if not seen or seen[-1] != status:
                seen.append(status)
            if status in (Status.STOPPED, Status.HOLDING):
                return seen
            if status == Status.LOCKED:
                raise MovementLockedError(146, ch, f"MCS channel {ch}: locked while moving")
            if time.monotonic() > deadline:
                self.stop_all([ch])
                raise DeviceTimeout(f"MCS channel {ch}: still {status.name} after {timeout_s} s")
            time.sleep(self.poll_interval_s)

    def stop_all(self, channels: Iterable[int]) -> list[int]:
        """Send ``S`` to every channel at once, whatever fails; return those not acknowledged.

        The stops go out as one burst (the controller queues them) before any reply is awaited,
        so they all reach the wire at once even from a silent controller; the replies that come
        within one transport deadline are then matched to their channels.
        """
        chans = list(channels)
        try:
            replies = self.transport.burst_lines([f":S{ch}" for ch in chans])
        except RigError as exc:
            _log.error("stop-all burst failed: %s", exc)
            return chans
        acknowledged = set()
        for reply in replies:
            try:
                name, values = parse_reply(reply)
            except ProtocolError:
                continue
            if name == "E" and len(values) == 2 and values[1] == 0:
                acknowledged.add(values[0])
            elif name == "E" and len(values) == 2:
                _log.error(
                    "stop of channel %d refused: %s",
                    values[0],
                    error_for(values[1], values[0], f":S{values[0]}"),
                )
        failed = [ch for ch in chans if ch not in acknowledged]
        if failed:
            _log.error("stop not acknowledged by channels %s", failed)
        return failed


class _Axis(ABC):
    """A closed-loop positioner channel in user units, with the safety rules of every move."""

    unit = ""

    def __init__(
        self,
        mcs: McsController,
        channel: int,
        *,
        direction: int,
        lo: float,
        hi: float,
        speed: float,
        max_speed: float,
        hold_ms: int,
        tolerance: float,
        move_timeout_s: float,
        name: str,
    ) -> None:
        if direction not in (1, -1):
            raise ValueError(f"{name}: direction must be 1 or -1, got {direction}")
        if not lo < hi:
            raise ValueError(f"{name}: soft limits must satisfy min < max, got {lo}, {hi}")
        if not 0 < speed <= max_speed:
            raise SpeedError(f"{name}: speed {speed} {self.unit}/s outside (0, {max_speed}]")
        self.mcs = mcs
        self.channel = channel
        self.direction = direction
        self.limits = (lo, hi)
        self.speed = speed
        self.hold_ms = hold_ms
        self.tolerance = tolerance
        self.move_timeout_s = move_timeout_s
        self.name = name
        self.last_statuses: list[Status] = []
        self._configured = False
        self._stale = True

    @abstractmethod
    def _to_native(self, value: float) -> int: ...

    @abstractmethod
    def _from_native(self, native: int) -> float: ...

    @abstractmethod
    def _read_native(self) -> int: ...

    @abstractmethod
    def _move_native(self, native: int) -> None: ...

    @abstractmethod
    def _set_native_limits(self, lo: int, hi: int) -> None: ...

    @abstractmethod
    def _read_native_limits(self) -> tuple[int, int]: ...

    def position(self) -> float:
        """Read the position from the controller (never computed from a target)."""
        value = self._from_native(self._read_native())
        self._stale = False
        return value

    def reference(self, *, direction: int = 0, autozero: bool = False, timeout_s: float = 30.0):
        """Find the reference mark (``FRM``), then set speed and limits on the controller."""
        self.mcs.find_reference(self.channel, direction, 0, autozero)
        self.finish_reference(timeout_s=timeout_s)

    def finish_reference(self, *, timeout_s: float = 30.0) -> None:
        """Wait for a started reference search, check it found the mark, then ``configure``."""
        self.mcs.wait_stopped(self.channel, timeout_s)
        if not self.mcs.physical_position_known(self.channel):
            raise ReferenceNotFoundError(144, self.channel, f"{self.name}: reference not found")
        self.configure()

    def configure(self) -> None:
        """Set the speed (``SCLS``) and the soft limits as controller range limits."""
        speed = round(abs(self._to_native(self.speed) - self._to_native(0.0)))
        self.mcs.set_speed(self.channel, speed)
        a, b = (self._to_native(v) for v in self.limits)
        self._set_native_limits(min(a, b), max(a, b))
        self._configured = True

    def move_to(self, target: float, *, on_poll: Callable[[], None] | None = None) -> float:
        """Move to ``target`` (soft limits, known position, speed checked); return the position.

        ``on_poll`` runs after every status poll while the axis moves.

        Raises ``BadTargetError`` (NaN, infinite), ``SoftLimitError`` or
        ``PositionUnknownError`` before anything is sent,
        ``EndStopError``/``RangeLimitError`` when the axis stopped short of the target.
        """
        self.start_move(target)
        return self.finish_move(target, on_poll=on_poll)

    def start_move(self, target: float) -> None:
        """Check ``target`` (as ``move_to``) and command the move without waiting for it."""
        lo, hi = self.limits
        if not math.isfinite(target):
            raise BadTargetError(f"{self.name}: target {target} {self.unit} is not a number")
        if not lo <= target <= hi:
            raise SoftLimitError(
                f"{self.name}: target {target:.6g} {self.unit} outside [{lo}, {hi}]"
            )
        if not self.mcs.physical_position_known(self.channel):
            raise PositionUnknownError(148, self.channel, f"{self.name}: physical position unknown")
        if not self._configured:
            self.configure()
        if self._stale:
            # The last move went unanswered: learn where the axis is before commanding it again.
            self.position()
        self._stale = True
        self._move_native(self._to_native(target))

    def finish_move(self, target: float, *, on_poll: Callable[[], None] | None = None) -> float:
        """Wait for a move started with ``start_move`` to end; return the position reached."""
        deadline = time.monotonic() + self.move_timeout_s
        while True:
            remaining = max(deadline - time.monotonic(), 0.0)
            self.last_statuses = self.mcs.wait_stopped(self.channel, remaining, on_poll=on_poll)
            reached = self.position()
            if abs(reached - target) <= self.tolerance:
                return reached
            # A late reply can pass for "stopped": only a second look that agrees ends it short.
            if self.mcs.status(self.channel) in (Status.STOPPED, Status.HOLDING):
                self._raise_short(target, reached)

    def move_by(self, delta: float) -> float:
        """Move by ``delta`` from the position read now; return the position reached."""
        return self.move_to(self.position() + delta)

    def stop(self) -> None:
        """Stop the axis."""
        self.mcs.stop(self.channel)

    def _raise_short(self, target: float, reached: float) -> None:
        lo, hi = (self._from_native(v) for v in self._read_native_limits())
        at_limit = lo != hi and min(abs(reached - lo), abs(reached - hi)) <= self.tolerance
        cls, code = (RangeLimitError, 147) if at_limit else (EndStopError, 142)
        raise cls(
            code,
            self.channel,
            f"{self.name}: stopped at {reached:.6g} {self.unit}, target {target:.6g}"
            + (" (range limit)" if at_limit else " (end stop)"),
        )


class LinearAxis(_Axis):
    """A linear positioner in µm (``MPA``/``GP``/``SPL``); ``direction`` -1 flips its sign.

    Soft limits ``min_um``/``max_um`` and ``speed_um_s`` are in user µm; a move lands within
    ``tolerance_um`` (default 0.05 µm) or raises.
    """

    unit = "um"

    def __init__(
        self,
        mcs: McsController,
        channel: int,
        *,
        min_um: float,
        max_um: float,
        speed_um_s: float,
        max_speed_um_s: float = 5000.0,
        direction: int = 1,
        hold_ms: int = 0,
        tolerance_um: float = 0.05,
        move_timeout_s: float = 60.0,
        name: str = "",
    ) -> None:
        super().__init__(
            mcs,
            channel,
            direction=direction,
            lo=min_um,
            hi=max_um,
            speed=speed_um_s,
            max_speed=max_speed_um_s,
            hold_ms=hold_ms,
            tolerance=tolerance_um,
            move_timeout_s=move_timeout_s,
            name=name or f"linear{channel}",
        )

    def _to_native(self, value: float) -> int:
        return round(self.direction * value * 1000.0)

    def _from_native(self, native: int) -> float:
        return self.direction * native / 1000.0

    def _read_native(self) -> int:
        return self.mcs.position_nm(self.channel)

    def _move_native(self, native: int) -> None:
        self.mcs.move_position_absolute(self.channel, native, self.hold_ms)

    def _set_native_limits(self, lo: int, hi: int) -> None:
        self.mcs.set_position_limit(self.channel, lo, hi)

    def _read_native_limits(self) -> tuple[int, int]:
        return self.mcs.position_limit(self.channel)


def split_udeg(total_udeg: int) -> tuple[int, int]:
    """Split a signed angle in micro-degrees into (angle 0..359999999, revolution)."""
    rev, angle = divmod(total_udeg, UDEG_PER_REV)
    return angle, rev


class RotaryAxis(_Axis):
    """A rotary positioner in radians (``MAA``/``GA``/``SAL``), counter-clockwise positive."""

    unit = "rad"

    def __init__(
        self,
        mcs: McsController,
        channel: int,
        *,
        min_rad: float,
        max_rad: float,
        speed_rad_s: float,
        max_speed_rad_s: float = 1.0,
        direction: int = 1,
        hold_ms: int = 0,
        tolerance_rad: float = 1e-5,
        move_timeout_s: float = 60.0,
        name: str = "",
    ) -> None:
        super().__init__(
            mcs,
            channel,
            direction=direction,
            lo=min_rad,
            hi=max_rad,
            speed=speed_rad_s,
            max_speed=max_speed_rad_s,
            hold_ms=hold_ms,
            tolerance=tolerance_rad,
            move_timeout_s=move_timeout_s,
            name=name or f"rotary{channel}",
        )

    def _to_native(self, value: float) -> int:
        return round(self.direction * math.degrees(value) * 1e6)

    def _from_native(self, native: int) -> float:
        return self.direction * math.radians(native / 1e6)

    def _read_native(self) -> int:
        angle, rev = self.mcs.angle(self.channel)
        return angle + rev * UDEG_PER_REV

    def _move_native(self, native: int) -> None:
        angle, rev = split_udeg(native)
        self.mcs.move_angle_absolute(self.channel, angle, rev, self.hold_ms)

    def _set_native_limits(self, lo: int, hi: int) -> None:
        self.mcs.set_angle_limit(self.channel, split_udeg(lo), split_udeg(hi))

    def _read_native_limits(self) -> tuple[int, int]:
        lo_a, lo_r, hi_a, hi_r = self.mcs.angle_limit(self.channel)
        return lo_a + lo_r * UDEG_PER_REV, hi_a + hi_r * UDEG_PER_REV


class Gripper:
    """An end-effector (gripper) channel opened and closed with ``MGOA``.

    ``open_value`` and ``closed_value`` are the controller's opening values for the open and
    the closed jaws; ``speed`` is the opening speed in the controller's units.
    """

    def __init__(
        self,
        mcs: McsController,
        channel: int,
        *,
        open_value: int,
        closed_value: int,
        speed: int,
        timeout_s: float = 10.0,
        name: str = "",
    ) -> None:
        self.mcs = mcs
        self.channel = channel
        self.open_value = open_value
        self.closed_value = closed_value
        self.speed = speed
        self.timeout_s = timeout_s
        self.name = name or f"gripper{channel}"

    def open(self) -> None:
        """Open the jaws and wait until the channel stops."""
        self._go(self.open_value)

    def close(self) -> None:
        """Close the jaws to the configured closing value and wait until the channel stops."""
        self._go(self.closed_value)

    def opening(self) -> int:
        """Read the opening value from the controller."""
        return self.mcs.gripper_opening(self.channel)

    def start_close(self) -> None:
        """Command the jaws closed without waiting (to close several grippers together)."""
        self.mcs.move_gripper_opening(self.channel, self.closed_value, self.speed)

    def wait(self) -> None:
        """Wait until the gripper channel stops."""
        self.mcs.wait_stopped(self.channel, self.timeout_s)

    def _go(self, value: int) -> None:
        self.mcs.move_gripper_opening(self.channel, value, self.speed)
        self.mcs.wait_stopped(self.channel, self.timeout_s)
