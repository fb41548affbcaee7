"""A Navitar two-motor controller emulator: the 7-byte register protocol over a byte stream.

Motors seek at their maximum velocity on the emulator's clock; status codes follow the
published register description. Frames with a bad checksum get no reply; the stream resyncs on
the next 0xFF. Uncertain points: docs/rig-protocol.md.
"""

from __future__ import annotations

import math

from rig.emulate.mcs import Clock

PRODUCT_ID = 0x4001
START = 0xFF
WRITE = 0x80
FRAME_BYTES = 7


def reply_frame(register: int, value: int) -> bytes:
    """The controller's answer: 0xFF, register, value as 4 bytes little-endian, checksum.

    Written from the protocol table (docs/rig-protocol.md), not with the driver's encoder, so
    that a framing mistake in one of them makes the tests fail instead of being mirrored.
    """
    body = [START, register & 0x7F] + [(value >> (8 * k)) & 0xFF for k in range(4)]
    return bytes([*body, (256 - sum(body) % 256) % 256])


class _Motor:
    def __init__(self, limit: int, velocity: int, position: int) -> None:
        self.limit = limit
        self.velocity = velocity
        self.p = float(position)
        self.goal = self.p
        self.state = 0
        self.t = 0.0

    def advance(self, now: float) -> None:
        dt = max(0.0, now - self.t)
        self.t = now
        if self.state == 0:
            return
        step = self.velocity * dt
        gap = self.goal - self.p
        if abs(gap) <= step:
            self.p = self.goal
            self.state = 0
        else:
            self.p += math.copysign(step, gap)

    def seek(self, goal: float, now: float, state: int | None = None) -> None:
        self.advance(now)
        self.goal = min(max(goal, 0.0), float(self.limit))
        self.state = state if state is not None else (4 if self.goal >= self.p else 7)
        if self.goal == self.p:
            self.state = 0

    def status(self) -> int:
        position = round(self.p)
        return (
            self.state | (0x100 if position <= 0 else 0) | (0x200 if position >= self.limit else 0)
        )


class NavitarEmulator:
    """The controller: feed it bytes, get 7-byte reply frames."""

    def __init__(
        self, clock: Clock, *, limit: int = 45_000, velocity: int = 30_000, power_up: int = 12_345
    ) -> None:
        self.clock = clock
        self.motors = {1: _Motor(limit, velocity, power_up), 2: _Motor(limit, velocity, power_up)}
        self.frames: list[bytes] = []
        self._buffer = b""

    def reset_input(self) -> None:
        """Forget a partly received frame (a new client connected)."""
        self._buffer = b""

    def feed(self, data: bytes) -> list[tuple[bytes, bytes]]:
        """Take received bytes; return (request frame, reply frame) for each valid frame."""
        self._buffer += data
        out = []
        while True:
            start = self._buffer.find(bytes([START]))
            if start < 0:
                self._buffer = b""
                break
            self._buffer = self._buffer[start:]
            if len(self._buffer) < FRAME_BYTES:
                break
            frame = self._buffer[:FRAME_BYTES]
            if sum(frame) & 0xFF:
                self._buffer = self._buffer[1:]
                continue
            self._buffer = self._buffer[FRAME_BYTES:]
            out.append((frame, self.handle(frame)))
        return out

    def tick(self) -> None:
        """Advance the motors to the clock's time."""
        now = self.clock.now()
        for motor in self.motors.values():
            motor.advance(now)

    def handle(self, frame: bytes) -> bytes:
        """Answer one valid frame."""
        self.clock.on_command()
        self.tick()
        self.frames.append(frame)
        register, write = frame[1] & 0x7F, bool(frame[1] & WRITE)
        value = int.from_bytes(frame[2:6], "little", signed=True)  # the table's signed 32 bits
        return reply_frame(register, self._access(register, value, write))

    def _access(self, register: int, value: int, write: bool) -> int:
        system = {0x01: PRODUCT_ID, 0x02: 1, 0x03: 20_140_601, 0x04: 3, 0x05: 1}
        if register in system:
            return system[register]
        motor = self.motors.get(register >> 4)
        if motor is None:
            return 0
        now = self.clock.now()
        offset = register & 0x0F
        if write and offset == 0x0:
            motor.seek(value, now)
        elif write and offset == 0x1:
            motor.seek(motor.p + value, now)
        elif write and offset == 0x3:
            if value == 0:
                motor.seek(0, now, state=1)
            elif value == 1:
                motor.seek(motor.limit, now, state=3)
            else:
                motor.advance(now)
                motor.goal, motor.state = motor.p, 0
        elif write and offset == 0x7 and value > 0:
            motor.velocity = value
        return {
            0x0: round(motor.goal),
            0x1: value if write else 0,
            0x2: round(motor.p),
            0x3: value if write else 0,
            0x4: motor.status(),
            0x7: motor.velocity,
            0xC: motor.limit,
        }.get(offset, 0)
