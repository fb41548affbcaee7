"""Exceptions of the rig layer: configuration, transport, device-reported and safety refusals."""

from __future__ import annotations

from pathlib import Path
from typing import Any


class RigError(Exception):
    """Base of every error the rig layer raises."""


class RigConfigError(RigError):
    """A rig configuration file that cannot be used: names the file, the key and the expectation."""

    def __init__(self, path: str | Path | None, message: str, *, key: str | None = None) -> None:
        self.path = None if path is None else Path(path)
        self.key = key
        where = "" if path is None else f"{Path(path).name}: "
        at = "" if key is None else f"key '{key}': "
        self.detail = message
        super().__init__(f"{where}{at}{message}" + (f" ({path})" if path is not None else ""))

    def __reduce__(self) -> tuple[Any, ...]:
        # Pickle (e.g. back from a worker process) by the constructor's own arguments.
        return _rebuild_config_error, (type(self), self.path, self.detail, self.key), self.__dict__


class TransportError(RigError):
    """The link to a device failed: nothing usable came back."""


class DeviceTimeout(TransportError):
    """A device did not answer a command completely within its deadline."""


class ProtocolError(TransportError):
    """A device answered with bytes that do not follow its protocol (garbled, wrong reply)."""


class DeviceError(RigError):
    """A device reported an error code (or the driver found the condition such a code names)."""

    def __init__(self, code: int, channel: int, message: str) -> None:
        self.code = code
        self.channel = channel
        super().__init__(message)

    def __reduce__(self) -> tuple[Any, ...]:
        return type(self), (self.code, self.channel, str(self)), self.__dict__


class CommandSyntaxError(DeviceError):
    """MCS codes 1-8: the command was malformed, unknown, out of range or in the wrong mode."""


class SensorError(DeviceError):
    """MCS codes 129, 140, 143: no sensor, sensor disabled or wrong sensor type."""


class EndStopError(DeviceError):
    """MCS code 142: a mechanical end stop stopped the positioner short of its target."""


class ReferenceNotFoundError(DeviceError):
    """MCS code 144: the reference mark was not found."""


class MovementLockedError(DeviceError):
    """MCS code 146: the controller is locked (e.g. the keep-alive expired); reset it."""


class RangeLimitError(DeviceError):
    """MCS code 147: the positioner stopped at the travel range limit set with SPL/SAL."""


class PositionUnknownError(DeviceError):
    """MCS code 148: the physical position is unknown (no reference found since power-up)."""


class SafetyError(RigError):
    """The driver refused a command that would break a safety rule; nothing was sent."""


class SoftLimitError(SafetyError):
    """A move target lies outside the axis's soft travel limits."""


class SpeedError(SafetyError):
    """A speed that is zero (unlimited on the MCS), negative or above the configured cap."""


class CollisionError(SafetyError):
    """A gripper path segment enters another gripper's keep-out box."""


class ZoomMismatchError(SafetyError):
    """A calibration made at another zoom than the optics are set to."""


def _rebuild_config_error(
    cls: type[RigConfigError], path: Path | None, detail: str, key: str | None
) -> RigConfigError:
    return cls(path, detail, key=key)
