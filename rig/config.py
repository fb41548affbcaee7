"""Rig configuration from TOML: links, channels, directions, soft limits, speeds, grippers, zoom.

Every table maps onto a frozen dataclass; an unknown (misspelt) key or a value of the wrong type
is a ``RigConfigError`` naming the file and the key. Example: rig/configs/simulated.toml.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rig.errors import RigConfigError

MANIPULATORS = ("N", "S", "W")
MAX_ROTARY_RAD_S = 1.0


@dataclass(frozen=True)
class LinkConfig:
    """A serial link to one controller."""

    port: str
    """Port name or pyserial URL (``/dev/ttyUSB0``, ``socket://host:port``, ``spy://...``)."""
    baudrate: int = 9600
    """Baud rate, bit/s (the Navitar controller uses 38400)."""
    read_timeout_s: float = 0.1
    """Bound on every single read, s."""
    deadline_s: float = 1.0
    """Overall time for one command and its reply, s."""


@dataclass(frozen=True)
class McsLinkConfig(LinkConfig):
    """The link to the MCS control unit and its size."""

    channels: int = 15
    """Number of channels of the control unit (``GNC``); every channel index lies below it."""


@dataclass(frozen=True)
class LinearAxisConfig:
    """One linear positioner channel."""

    channel: int
    """MCS channel index."""
    min_um: float
    """Soft travel limit, low end, µm of the sensor reading."""
    max_um: float
    """Soft travel limit, high end, µm."""
    speed_um_s: float = 1000.0
    """Closed-loop speed, µm/s (never 0: that is unlimited on the MCS)."""
    direction: int = 1
    """+1, or -1 when the channel counts against the manipulator frame's axis."""
    hold_ms: int = 0
    """Time to hold the target after a move, ms (60000 holds forever)."""


@dataclass(frozen=True)
class RotaryAxisConfig:
    """The rotary stage channel."""

    channel: int
    """MCS channel index."""
    min_rad: float = -3.3
    """Soft travel limit, low end, rad."""
    max_rad: float = 3.3
    """Soft travel limit, high end, rad."""
    speed_rad_s: float = 0.5
    """Closed-loop speed, rad/s."""
    direction: int = 1
    """+1 when the channel turns counter-clockwise seen from above, else -1."""
    hold_ms: int = 0
    """Time to hold the target after a move, ms."""


@dataclass(frozen=True)
class GripperConfig:
    """One gripper end-effector channel."""

    channel: int
    """MCS channel index."""
    open_value: int = 0
    """MGOA opening value of the open jaws, controller units."""
    closed_value: int = 3000
    """MGOA opening value that closes the jaws on a fibre, controller units."""
    speed: int = 10000
    """MGOA speed, controller units."""


@dataclass(frozen=True)
class ManipulatorConfig:
    """A 3-DOF manipulator with its gripper."""

    x: LinearAxisConfig
    """Axis along the manipulator frame's x."""
    y: LinearAxisConfig
    """Axis along y."""
    z: LinearAxisConfig
    """Axis along z."""
    gripper: GripperConfig
    """Its gripper."""
    keep_out_half_um: tuple[float, float, float] = (400.0, 400.0, 400.0)
    """Half extents of the box kept clear around the jaws, µm, common frame."""
    common_from_sensor: tuple[tuple[float, ...], ...] = (
        (1.0, 0.0, 0.0, 0.0),
        (0.0, 1.0, 0.0, 0.0),
        (0.0, 0.0, 1.0, 0.0),
    )
    """3x4 rigid map (rows) from sensor readings (µm) to the common frame (µm)."""


@dataclass(frozen=True)
class ZoomConfig:
    """The Navitar zoom and its calibration table."""

    counts: tuple[int, ...] = (0, 45000)
    """Motor counts of the table, increasing."""
    magnification: tuple[float, ...] = (0.58, 7.0)
    """Magnification at each count, increasing, 0.58-7.00."""
    motor: int = 1
    """Controller motor (1 or 2) that drives the zoom."""
    calibrated_zoom: float | None = None
    """Magnification the camera calibration holds for; a run refuses another."""


@dataclass(frozen=True)
class RigConfig:
    """The whole platform."""

    mcs: McsLinkConfig
    """Link to the SmarAct MCS control unit."""
    manipulators: dict[str, ManipulatorConfig]
    """North, south and west manipulators, keyed N, S, W."""
    rotary: RotaryAxisConfig
    """Rotary sample stage."""
    xy_x: LinearAxisConfig
    """xy sample stage, x channel."""
    xy_y: LinearAxisConfig
    """xy sample stage, y channel."""
    navitar: LinkConfig | None = None
    """Link to the Navitar motor controller (none: no motorised zoom)."""
    zoom: ZoomConfig = field(default_factory=ZoomConfig)
    """Zoom calibration."""
    keep_alive_ms: int = 0
    """MCS keep-alive armed at start, ms (0: off)."""
    max_speed_um_s: float = 5000.0
    """Cap on every linear speed, µm/s."""
    poll_interval_s: float = 0.01
    """Pause between status polls, s."""
    move_timeout_s: float = 60.0
    """Longest a single move may take, s."""


def load_rig_config(path: str | Path) -> RigConfig:
    """Read a rig TOML file into a ``RigConfig``."""
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise RigConfigError(path, "file does not exist") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise RigConfigError(path, f"not valid TOML: {exc}") from None
    config = _build(RigConfig, doc, path, "")
    _validate(config, path)
    return config


def _validate(config: RigConfig, path: Path) -> None:
    if set(config.manipulators) != set(MANIPULATORS):
        raise RigConfigError(path, "needs exactly the tables N, S and W", key="manipulators")
    linear = {f"xy_{a}": getattr(config, f"xy_{a}") for a in "xy"}
    for name, m in config.manipulators.items():
        linear |= {f"manipulators.{name}.{a}": getattr(m, a) for a in "xyz"}
        T = m.common_from_sensor
        if len(T) != 3 or any(len(row) != 4 for row in T):
            raise RigConfigError(
                path, "expected 3 rows of 4", key=f"manipulators.{name}.common_from_sensor"
            )
        R = [row[:3] for row in T]
        for i in range(3):
            for j in range(3):
                dot = sum(R[k][i] * R[k][j] for k in range(3))
                if abs(dot - (i == j)) > 1e-6:
                    raise RigConfigError(
                        path,
                        "the 3x3 part must be a rotation",
                        key=f"manipulators.{name}.common_from_sensor",
                    )
        det = (
            R[0][0] * (R[1][1] * R[2][2] - R[1][2] * R[2][1])
            - R[0][1] * (R[1][0] * R[2][2] - R[1][2] * R[2][0])
            + R[0][2] * (R[1][0] * R[2][1] - R[1][1] * R[2][0])
        )
        if det <= 0:  # a mirror would put the keep-out boxes on the wrong side
            raise RigConfigError(
                path,
                "the 3x3 part must be a rotation, not a reflection (determinant +1)",
                key=f"manipulators.{name}.common_from_sensor",
            )
        if any(h < 0 for h in m.keep_out_half_um):
            raise RigConfigError(
                path, "half extents must be >= 0", key=f"manipulators.{name}.keep_out_half_um"
            )
    for key, a in linear.items():
        _check_axis(path, key, a.direction, a.min_um, a.max_um, a.speed_um_s, config.max_speed_um_s)
    r = config.rotary
    _check_axis(path, "rotary", r.direction, r.min_rad, r.max_rad, r.speed_rad_s, MAX_ROTARY_RAD_S)
    keyed = {f"{key}.channel": a.channel for key, a in linear.items()} | {
        "rotary.channel": r.channel
    }
    keyed |= {
        f"manipulators.{n}.gripper.channel": m.gripper.channel
        for n, m in config.manipulators.items()
    }
    n_channels = config.mcs.channels
    if n_channels < 1:
        raise RigConfigError(path, f"expected at least 1, got {n_channels}", key="mcs.channels")
    for key, ch in keyed.items():
        if not 0 <= ch < n_channels:
            raise RigConfigError(
                path, f"channel {ch} outside the controller's 0..{n_channels - 1}", key=key
            )
    channels = list(keyed.values())
    if len(set(channels)) != len(channels):
        raise RigConfigError(path, f"channels used twice in {sorted(channels)}", key="channel")
    z = config.zoom
    if len(z.counts) != len(z.magnification) or len(z.counts) < 2:
        raise RigConfigError(path, "counts and magnification need 2+ values each", key="zoom")
    if z.motor not in (1, 2):
        raise RigConfigError(path, "expected 1 or 2", key="zoom.motor")


def _check_axis(
    path: Path, key: str, direction: int, lo: float, hi: float, speed: float, cap: float
):
    if direction not in (1, -1):
        raise RigConfigError(path, "expected 1 or -1", key=f"{key}.direction")
    if not lo < hi:
        raise RigConfigError(path, f"soft limits need min < max, got {lo}, {hi}", key=key)
    if not 0 < speed <= cap:
        raise RigConfigError(path, f"speed {speed} outside (0, {cap}]", key=key)


def config_to_dict(config: Any) -> dict[str, Any]:
    """The config as plain data (for writing beside a run's artifacts)."""
    return dataclasses.asdict(config)


def _build(cls: type, table: Any, path: Path, prefix: str) -> Any:
    if not isinstance(table, dict):
        raise RigConfigError(path, "expected a table", key=prefix or None)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    hints = typing.get_type_hints(cls)
    for key in table:
        if key not in fields:
            known = ", ".join(sorted(fields))
            raise RigConfigError(
                path, f"unknown key; {cls.__name__} knows: {known}", key=prefix + key
            )
    kwargs = {}
    for name, f in fields.items():
        if name in table:
            kwargs[name] = _value(table[name], hints[name], path, prefix + name)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise RigConfigError(path, "missing required key", key=prefix + name)
    return cls(**kwargs)


def _value(value: Any, hint: Any, path: Path, key: str) -> Any:
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        inner = next(a for a in args if a is not type(None))
        return _value(value, inner, path, key)
    if dataclasses.is_dataclass(hint):
        return _build(hint, value, path, key + ".")  # type: ignore[arg-type]
    if origin is dict:
        if not isinstance(value, dict):
            raise RigConfigError(path, "expected a table", key=key)
        return {k: _value(v, args[1], path, f"{key}.{k}") for k, v in value.items()}
    if origin is tuple:
        if not isinstance(value, list):
            raise RigConfigError(path, "expected an array", key=key)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_value(v, args[0], path, key) for v in value)
        if len(value) != len(args):
            raise RigConfigError(path, f"expected {len(args)} values", key=key)
        return tuple(_value(v, a, path, key) for v, a in zip(value, args, strict=True))
    if hint is float and isinstance(value, int | float) and not isinstance(value, bool):
        if not math.isfinite(value):
            # TOML has inf and nan; a limit or speed of inf would switch a safety check off.
            raise RigConfigError(path, f"expected a finite number, got {value!r}", key=key)
        return float(value)
    if hint is int and isinstance(value, int) and not isinstance(value, bool):
        return value
    if hint in (str, bool) and isinstance(value, hint):
        return value
    raise RigConfigError(
        path, f"expected {getattr(hint, '__name__', hint)}, got {value!r}", key=key
    )
