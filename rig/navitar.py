"""Navitar motor controller driver: the 7-byte register protocol, and the zoom as magnification.

A frame is ``0xFF``, the register (bit 7 set for a write), the 32-bit value little-endian and a
checksum byte so that all seven bytes sum to 0 mod 256; the controller answers every frame with
one frame of the same form (bit 7 clear). Sources and uncertain points: docs/rig-protocol.md.
"""

from __future__ import annotations

import bisect
import itertools
import struct
import time
from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum

from rig.errors import DeviceTimeout, ProtocolError, SoftLimitError, ZoomMismatchError
from rig.transport import Transport

START = 0xFF
WRITE = 0x80
FRAME_BYTES = 7
MIN_MAGNIFICATION = 0.58
MAX_MAGNIFICATION = 7.00


class Register(IntEnum):
    """Controller registers; per-motor registers are given for motor 1 (motor 2: +0x10)."""

    PRODUCT_ID = 0x01
    """Read only: 0x4001 for the motor controller."""
    VERSION_HW = 0x02
    VERSION_DATE = 0x03
    VERSION_SW = 0x04
    PRODUCT_SUBCLASS = 0x05
    """Read only: 1 two-phase stepper, 2 five-phase, 3 DC encoder."""
    TARGET = 0x10
    """Seek to this absolute position, counts."""
    INCREMENT = 0x11
    """Seek by this many counts from the current position."""
    CURRENT = 0x12
    """Current position, counts."""
    LIMIT = 0x13
    """Limit seek: write 0 to home, 1 to drive to the limit, 2 to abort motion."""
    STATUS = 0x14
    """Bits 0-7 the motion state (0 idle), bit 8 on the home sensor, bit 9 on the limit."""
    SETUP_MAX_VELOCITY = 0x17
    SETUP_LIMIT = 0x1C
    """Read: the motor's limit position, counts."""


def register_for(register: Register, motor: int) -> int:
    """Register address of ``register`` for ``motor`` (1 or 2); system registers unchanged."""
    if register < 0x10:
        return int(register)
    return int(register) + 0x10 * (motor - 1)


def checksum(first_six: bytes) -> int:
    """The seventh byte that makes all seven sum to 0 mod 256."""
    return (-sum(first_six)) & 0xFF


def encode_frame(register: int, value: int = 0, *, write: bool = False) -> bytes:
    """Build a 7-byte frame reading (value 0) or writing ``register``."""
    head = bytes([START, (register | WRITE) if write else register]) + struct.pack("<i", value)
    return head + bytes([checksum(head)])


def decode_frame(frame: bytes) -> tuple[int, int, bool]:
    """Return (register, value, write flag) of a frame; ``ProtocolError`` if malformed."""
    if len(frame) != FRAME_BYTES or frame[0] != START:
        raise ProtocolError(f"Navitar: malformed frame {frame.hex(' ')}")
    if sum(frame) & 0xFF:
        raise ProtocolError(f"Navitar: bad checksum in frame {frame.hex(' ')}")
    (value,) = struct.unpack("<i", frame[2:6])
    return frame[1] & 0x7F, value, bool(frame[1] & WRITE)


@dataclass(frozen=True)
class MotorStatus:
    """Decoded status register."""

    state: int  # 0 idle; 1 to home; 2 off home; 3 to limit; 4-6 forward; 7-9 reverse; 11-12 abort
    on_home: bool
    on_limit: bool

    @property
    def idle(self) -> bool:
        """True when the motor does not move."""
        return self.state == 0


class NavitarController:
    """One motor of a Navitar motor controller on a transport.

    Parameters
    ----------
    transport
        The link (38400 8N1 on the real controller).
    motor
        Which motor drives the zoom: 1 or 2.
    poll_interval_s
        Pause between status reads while waiting, seconds.
    """

    def __init__(self, transport: Transport, *, motor: int = 1, poll_interval_s: float = 0.01):
        if motor not in (1, 2):
            raise ValueError(f"Navitar motor must be 1 or 2, got {motor}")
        self.transport = transport
        self.motor = motor
        self.poll_interval_s = poll_interval_s

    def read(self, register: Register) -> int:
        """Read a register."""
        return self._exchange(register, 0, write=False)

    def write(self, register: Register, value: int) -> int:
        """Write a register; return the value the controller answered."""
        return self._exchange(register, value, write=True)

    def product_id(self) -> int:
        """The product identifier (0x4001 for the motor controller)."""
        return self.read(Register.PRODUCT_ID)

    def position(self) -> int:
        """Current position, counts."""
        return self.read(Register.CURRENT)

    def limit_counts(self) -> int:
        """The motor's limit position, counts."""
        return self.read(Register.SETUP_LIMIT)

    def status(self) -> MotorStatus:
        """Decoded status register."""
        raw = self.read(Register.STATUS)
        return MotorStatus(raw & 0xFF, bool(raw & 0x100), bool(raw & 0x200))

    def seek(self, counts: int) -> None:
        """Start a seek to ``counts``."""
        self.write(Register.TARGET, counts)

    def home(self) -> None:
        """Start the home seek."""
        self.write(Register.LIMIT, 0)

    def abort(self) -> None:
        """Abort any motion."""
        self.write(Register.LIMIT, 2)

    def wait_idle(self, timeout_s: float) -> MotorStatus:
        """Poll the status until idle; abort and raise ``DeviceTimeout`` after ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while True:
            status = self.status()
            if status.idle:
                return status
            if time.monotonic() > deadline:
                self.abort()
                raise DeviceTimeout(f"Navitar motor {self.motor}: still moving after {timeout_s} s")
            time.sleep(self.poll_interval_s)

    def _exchange(self, register: Register, value: int, *, write: bool) -> int:
        address = register_for(register, self.motor)
        frame = encode_frame(address, value, write=write)
        note = f"{'write' if write else 'read'} {register.name}[{self.motor}]" + (
            f" = {value}" if write else ""
        )
        reply = self.transport.exchange_frame(
            frame, FRAME_BYTES, note=note, reply_note=_describe_reply
        )
        got_register, got_value, got_write = decode_frame(reply)
        if got_register != address or got_write:
            raise ProtocolError(f"Navitar: reply for register {got_register:#x} to {note}")
        return got_value


def _describe_reply(frame: bytes) -> str:
    try:
        register, value, _ = decode_frame(frame)
    except ProtocolError as exc:
        return str(exc)
    return f"register {register:#04x} = {value}"


@dataclass(frozen=True)
class ZoomTable:
    """Calibration of motor counts to magnification, both increasing; linear in between."""

    counts: tuple[int, ...]  # (K,) motor counts
    magnification: tuple[float, ...]  # (K,) optical magnification, 0.58X to 7.00X

    def __post_init__(self) -> None:
        if len(self.counts) != len(self.magnification) or len(self.counts) < 2:
            raise ValueError("zoom table needs two or more (counts, magnification) pairs")
        if any(b <= a for a, b in itertools.pairwise(self.counts)):
            raise ValueError("zoom table counts must increase")
        mags = self.magnification
        if any(b <= a for a, b in itertools.pairwise(mags)):
            raise ValueError("zoom table magnifications must increase")
        if mags[0] < MIN_MAGNIFICATION - 1e-9 or mags[-1] > MAX_MAGNIFICATION + 1e-9:
            raise ValueError(f"magnifications must lie in {MIN_MAGNIFICATION}-{MAX_MAGNIFICATION}")

    def to_magnification(self, counts: float) -> float:
        """Magnification at ``counts`` (clamped to the table's ends)."""
        return _interp(counts, self.counts, self.magnification)

    def to_counts(self, magnification: float) -> int:
        """Counts giving ``magnification``; ``SoftLimitError`` outside the table."""
        lo, hi = self.magnification[0], self.magnification[-1]
        if not lo <= magnification <= hi:
            raise SoftLimitError(f"zoom {magnification}X outside the calibrated {lo}X-{hi}X")
        return round(_interp(magnification, self.magnification, self.counts))


def _interp(x: float, xs: Sequence[float], ys: Sequence[float]) -> float:
    i = min(max(bisect.bisect_right(xs, x), 1), len(xs) - 1)
    x0, x1, y0, y1 = xs[i - 1], xs[i], ys[i - 1], ys[i]
    t = min(max((x - x0) / (x1 - x0), 0.0), 1.0)
    return y0 + t * (y1 - y0)


class NavitarZoom:
    """The zoom optics: magnification through a ``ZoomTable``."""

    def __init__(
        self, controller: NavitarController, table: ZoomTable, *, timeout_s: float = 20.0
    ) -> None:
        self.controller = controller
        self.table = table
        self.timeout_s = timeout_s

    def home(self) -> None:
        """Seek home and wait (the count scale starts there)."""
        self.controller.home()
        self.controller.wait_idle(self.timeout_s)

    def set_magnification(self, magnification: float) -> float:
        """Drive to ``magnification``; return the magnification read back."""
        self.controller.seek(self.table.to_counts(magnification))
        self.controller.wait_idle(self.timeout_s)
        return self.magnification()

    def magnification(self) -> float:
        """The magnification at the position read now."""
        return self.table.to_magnification(self.controller.position())


def check_calibration_zoom(calibration_zoom: float | None, zoom: float, *, rtol: float = 0.01):
    """Refuse a calibration made at another zoom than ``zoom`` (``None``: not recorded, refused)."""
    if calibration_zoom is None:
        raise ZoomMismatchError(f"the calibration records no zoom; the optics are at {zoom:.3g}X")
    if abs(calibration_zoom - zoom) > rtol * calibration_zoom:
        raise ZoomMismatchError(
            f"the calibration holds for {calibration_zoom:.3g}X, the optics are at {zoom:.3g}X"
        )
