"""The platform assembled from a rig config: N, S, W manipulators, grippers, stages and zoom.

Every motion goes through ``Rig.guard``: any error, timeout, exception or Ctrl-C stops all
axes before it propagates. Gripper moves are single-axis segments, each checked against the
other grippers' keep-out boxes before it is commanded.
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from rig.config import (
    MANIPULATORS,
    LinearAxisConfig,
    LinkConfig,
    ManipulatorConfig,
    RigConfig,
)
from rig.errors import BadTargetError, RigConfigError, RigError, ZoomMismatchError
from rig.mcs import Gripper, LinearAxis, McsController, RotaryAxis
from rig.navitar import NavitarController, NavitarZoom, ZoomTable, check_calibration_zoom
from rig.safety import KeepOut, check_region, check_segment
from rig.transport import TrafficLog, Transport

_log = logging.getLogger("fiberbond.rig.platform")

AXES = ("x", "y", "z")


@dataclass
class Manipulator:
    """A 3-DOF manipulator (x, y, z in µm of its sensor frame) with its gripper."""

    name: str
    axes: tuple[LinearAxis, LinearAxis, LinearAxis]
    gripper: Gripper
    keep_out_half_um: np.ndarray  # (3,) half extents in the common frame
    common_from_sensor: np.ndarray  # (3, 4) rigid map, sensor µm -> common µm

    def position_um(self) -> np.ndarray:
        """(3,) sensor position read now from the controller."""
        return np.array([axis.position() for axis in self.axes])

    def to_common(self, p_um: np.ndarray) -> np.ndarray:
        """Map a (3,) sensor position into the common frame."""
        return (
            self.common_from_sensor[:, :3] @ np.asarray(p_um, float) + self.common_from_sensor[:, 3]
        )


class _Heartbeat:
    """Feed the MCS keep-alive from a thread: the controller stops all axes if this host dies."""

    def __init__(self, mcs: McsController, period_s: float) -> None:
        self._mcs = mcs
        self._period_s = period_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="mcs-keep-alive", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(self._period_s):
            try:
                self._mcs.num_channels()
            except RigError as exc:
                _log.error("keep-alive command failed: %s", exc)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()


class Rig:
    """The platform on its controllers.

    Build it with ``Rig.open(config)``; ``initialise()`` sets synchronous mode, finds every
    reference, sets speeds and limits, arms the keep-alive (fed from a thread until
    ``close()``) and homes the zoom.
    """

    def __init__(
        self,
        config: RigConfig,
        mcs: McsController,
        zoom: NavitarZoom | None,
        transports: Sequence[Transport],
    ) -> None:
        self.config = config
        self.mcs = mcs
        self.zoom = zoom
        self._transports = list(transports)
        self._heartbeat: _Heartbeat | None = None
        common = {"max_speed_um_s": config.max_speed_um_s, "move_timeout_s": config.move_timeout_s}
        self.manipulators = {
            name: _manipulator(mcs, name, config.manipulators[name], common)
            for name in MANIPULATORS
        }
        r = config.rotary
        self.rotary = RotaryAxis(
            mcs,
            r.channel,
            min_rad=r.min_rad,
            max_rad=r.max_rad,
            speed_rad_s=r.speed_rad_s,
            direction=r.direction,
            hold_ms=r.hold_ms,
            move_timeout_s=config.move_timeout_s,
            name="rotary",
        )
        self.xy = (
            _linear(mcs, config.xy_x, "xy.x", common),
            _linear(mcs, config.xy_y, "xy.y", common),
        )

    @classmethod
    def open(
        cls,
        config: RigConfig,
        *,
        traffic: TrafficLog | None = None,
        mcs_port: str | None = None,
        navitar_port: str | None = None,
    ) -> Rig:
        """Open the links of ``config`` (ports may be overridden) and build the rig."""
        traffic = TrafficLog() if traffic is None else traffic
        mcs_t = _transport(config.mcs, "mcs", mcs_port, traffic)
        transports = [mcs_t]
        zoom = None
        if config.navitar is not None:
            nav_t = _transport(config.navitar, "navitar", navitar_port, traffic)
            transports.append(nav_t)
            table = ZoomTable(config.zoom.counts, config.zoom.magnification)
            controller = NavitarController(
                nav_t, motor=config.zoom.motor, poll_interval_s=config.poll_interval_s
            )
            zoom = NavitarZoom(controller, table)
        mcs = McsController(mcs_t, poll_interval_s=config.poll_interval_s)
        return cls(config, mcs, zoom, transports)

    @property
    def channels(self) -> list[int]:
        """Every MCS channel the rig drives."""
        out = [a.channel for m in self.manipulators.values() for a in m.axes]
        out += [m.gripper.channel for m in self.manipulators.values()]
        return [*out, self.rotary.channel, self.xy[0].channel, self.xy[1].channel]

    def linear_axes(self) -> list[LinearAxis]:
        """Every linear axis: manipulators, then the xy stage."""
        return [a for m in self.manipulators.values() for a in m.axes] + list(self.xy)

    def initialise(self, *, reference_direction: int = 0) -> None:
        """Synchronous mode, references, speeds and limits, keep-alive, zoom home."""
        with self.guard():
            self.mcs.set_synchronous()
            found = self.mcs.num_channels()
            if found < self.config.mcs.channels:
                raise RigConfigError(
                    None,
                    f"the controller has {found} channels, the config expects"
                    f" {self.config.mcs.channels}",
                    key="mcs.channels",
                )
            for axis in [*self.linear_axes(), self.rotary]:
                self.mcs.find_reference(axis.channel, reference_direction, 0, False)
            # All searches run at once; then each is awaited, checked and configured.
            for axis in [*self.linear_axes(), self.rotary]:
                axis.finish_reference()
            if self.config.keep_alive_ms:
                self.mcs.set_keep_alive(self.config.keep_alive_ms)
                self._heartbeat = _Heartbeat(self.mcs, self.config.keep_alive_ms / 3000.0)
            if self.zoom is not None:
                self.zoom.home()

    def stop_all(self) -> list[int]:
        """Stop every MCS channel and the zoom, whatever fails; return channels not stopped."""
        failed = self.mcs.stop_all(self.channels)
        if self.zoom is not None:
            try:
                self.zoom.controller.abort()
            except Exception as exc:
                _log.error("zoom abort failed: %s", exc)
        return failed

    @contextmanager
    def guard(self) -> Iterator[None]:
        """Stop all axes on any error, timeout, exception or Ctrl-C inside the block."""
        try:
            yield
        except BaseException:
            _log.error("stopping all axes after an error")
            self.stop_all()
            raise

    def keep_outs(self, exclude: str | None = None) -> list[KeepOut]:
        """The keep-out boxes of every gripper but ``exclude``, at positions read now."""
        return [
            KeepOut(m.name, m.to_common(m.position_um()), m.keep_out_half_um)
            for m in self.manipulators.values()
            if m.name != exclude
        ]

    def move_axis(
        self,
        manipulator: str,
        axis: str,
        target_um: float,
        *,
        on_poll: Callable[[], None] | None = None,
    ) -> float:
        """Move one axis of a manipulator after the collision check; return the position.

        ``on_poll`` runs after every status poll while the axis moves (a force sensor read
        during a pull, say).
        """
        m = self.manipulators[manipulator]
        k = AXES.index(axis)
        with self.guard():
            # Checked before the collision test, which a NaN would fail for the wrong reason.
            _check_finite(f"{manipulator}.{axis}", [target_um])
            start = m.position_um()
            end = start.copy()
            end[k] = target_um
            mover = KeepOut(m.name, m.to_common(start), m.keep_out_half_um)
            check_segment(mover, m.to_common(end), self.keep_outs(exclude=m.name))
            return m.axes[k].move_to(target_um, on_poll=on_poll)

    def move_axes_together(self, manipulator: str, targets_um: dict[str, float]) -> np.ndarray:
        """Move several axes of a manipulator at once (e.g. ``{"x": .., "y": ..}``).

        Each axis runs at its own speed, so the path is not straight: the whole box spanned by
        the start and the end is checked against the other grippers' boxes (`check_region`)
        before anything is sent. Returns the position read after the move.
        """
        m = self.manipulators[manipulator]
        with self.guard():
            _check_finite(manipulator, list(targets_um.values()))
            start = m.position_um()
            end = start.copy()
            for axis, value in targets_um.items():
                end[AXES.index(axis)] = value
            corners = np.array(
                [[(start if bit == "0" else end)[k] for k, bit in enumerate(f"{i:03b}")]
                 for i in range(8)]
            )  # fmt: skip
            mover = KeepOut(m.name, m.to_common(start), m.keep_out_half_um)
            check_region(
                mover, np.array([m.to_common(c) for c in corners]), self.keep_outs(exclude=m.name)
            )
            started = []
            for axis, value in targets_um.items():
                m.axes[AXES.index(axis)].start_move(value)
                started.append((axis, value))
            for axis, value in started:
                m.axes[AXES.index(axis)].finish_move(value)
            return m.position_um()

    def move_manipulator(
        self, manipulator: str, target_um: Sequence[float], *, order: str = "xyz"
    ) -> np.ndarray:
        """Move a manipulator to ``target_um`` (3,) axis by axis in ``order`` (paper: ΔX ΔY ΔZ)."""
        _check_finite(manipulator, target_um)
        for axis in order:
            self.move_axis(manipulator, axis, float(target_um[AXES.index(axis)]))
        return self.manipulators[manipulator].position_um()

    def close_grippers(self, names: Sequence[str] = MANIPULATORS) -> None:
        """Close the named grippers together: all are commanded, then each is awaited."""
        with self.guard():
            for name in names:
                self.manipulators[name].gripper.start_close()
            for name in names:
                self.manipulators[name].gripper.wait()

    def open_grippers(self, names: Sequence[str] = MANIPULATORS) -> None:
        """Open the named grippers."""
        with self.guard():
            for name in names:
                self.manipulators[name].gripper.open()

    def rotate_stage(self, alpha_rad: float) -> float:
        """Turn the rotary stage to the absolute angle ``alpha_rad``; return the angle read back."""
        with self.guard():
            return self.rotary.move_to(alpha_rad)

    def turn_stage_by(self, delta_rad: float) -> float:
        """Turn the rotary stage by ``delta_rad`` from where it is (the alpha of Eq. 9 is such a
        relative turn, counter-clockwise seen from above); return the angle read back."""
        with self.guard():
            return self.rotary.move_by(delta_rad)

    def move_xy(self, x_um: float, y_um: float) -> tuple[float, float]:
        """Move the xy stage, x then y; return the positions read back."""
        with self.guard():
            return self.xy[0].move_to(x_um), self.xy[1].move_to(y_um)

    def zoom_to(self, magnification: float) -> float:
        """Set the zoom (``SafetyError`` outside the table); return the magnification read back."""
        if self.zoom is None:
            raise RigConfigError(None, "this rig has no motorised zoom", key="navitar")
        with self.guard():
            return self.zoom.set_magnification(magnification)

    def check_calibration_zoom(self, calibration_zoom: float | None) -> float:
        """Refuse a calibration made at another zoom; return the zoom read now.

        Without a motorised zoom the configured ``zoom.calibrated_zoom`` is the optics' zoom.
        """
        if self.zoom is not None:
            zoom = self.zoom.magnification()
        elif self.config.zoom.calibrated_zoom is not None:
            zoom = self.config.zoom.calibrated_zoom
        else:
            raise ZoomMismatchError("the optics' zoom is unknown: no Navitar and no zoom in config")
        check_calibration_zoom(calibration_zoom, zoom)
        return zoom

    def close(self) -> None:
        """Stop feeding and disarm the keep-alive, then close the links."""
        if self._heartbeat is not None:
            self._heartbeat.stop()
            self._heartbeat = None
            try:
                self.mcs.set_keep_alive(0)
            except RigError as exc:
                _log.error("could not disarm the keep-alive: %s", exc)
        for t in self._transports:
            t.close()

    def __enter__(self) -> Rig:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _check_finite(name: str, target_um: Sequence[float]) -> None:
    """Refuse a target with a NaN or infinite coordinate before any axis moves."""
    if not all(math.isfinite(v) for v in target_um):
        raise BadTargetError(f"{name}: target {list(target_um)} µm is not a number")


def _transport(link: LinkConfig, name: str, port: str | None, traffic: TrafficLog) -> Transport:
    """Open the transport of one controller link, at ``port`` if given instead of its own."""
    return Transport(
        port or link.port,
        name=name,
        baudrate=link.baudrate,
        read_timeout_s=link.read_timeout_s,
        deadline_s=link.deadline_s,
        traffic=traffic,
    )


def _linear(
    mcs: McsController, c: LinearAxisConfig, name: str, common: dict[str, float]
) -> LinearAxis:
    return LinearAxis(
        mcs,
        c.channel,
        min_um=c.min_um,
        max_um=c.max_um,
        speed_um_s=c.speed_um_s,
        direction=c.direction,
        hold_ms=c.hold_ms,
        name=name,
        **common,
    )


def _manipulator(
    mcs: McsController, name: str, c: ManipulatorConfig, common: dict[str, float]
) -> Manipulator:
    axes = (
        _linear(mcs, c.x, f"{name}.x", common),
        _linear(mcs, c.y, f"{name}.y", common),
        _linear(mcs, c.z, f"{name}.z", common),
    )
    g = c.gripper
    gripper = Gripper(
        mcs,
        g.channel,
        open_value=g.open_value,
        closed_value=g.closed_value,
        speed=g.speed,
        name=f"{name}.gripper",
    )
    T = np.asarray(c.common_from_sensor, float)
    return Manipulator(name, axes, gripper, np.asarray(c.keep_out_half_um, float), T)
