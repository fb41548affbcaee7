"""An MCS (first generation) controller emulator: the ASCII protocol in synchronous mode.

Each channel is a linear or rotary positioner, or a gripper end effector, with a physical
position, end stops, a reference mark and a sensor zero. Closed-loop motion runs at the set
speed on the emulator's clock; ``GS`` changes while moving; positions are unknown until ``FRM``;
the keep-alive (on real time: it supervises the link) stops all channels and locks the system;
garbage is answered ``:E-1,1``.
Behaviour and its uncertain points: docs/rig-protocol.md.
"""

from __future__ import annotations

import logging
import math
import random
import re
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal, Protocol

UDEG_PER_REV = 360_000_000
HOLD_FOREVER_MS = 60_000
MAX_SPEED = 100_000_000
UNLIMITED_SPEED = 20_000_000  # nm/s (or µ°/s) travelled when the speed is set to 0
INT32 = 2**31 - 1
MAX_LINE_BYTES = 512
"""Longest command line taken: the driver's longest line (256 bytes) with as much slack."""
_log = logging.getLogger("fiberbond.rig.emulate")
_COMMAND = re.compile(r"^:([A-Z]+)(-?\d+(?:,-?\d+)*)?$")


class Clock(Protocol):
    """What the emulators need of a clock."""

    def now(self) -> float: ...

    def on_command(self) -> None: ...


@dataclass(frozen=True)
class ChannelSpec:
    """One emulated channel; positions are physical (nm or µ°), as the mechanics see them."""

    kind: Literal["linear", "rotary", "gripper"] = "linear"
    travel: tuple[int, int] = (0, 12_000_000)
    """End stops, nm (linear) or µ° (rotary); the gripper's opening range."""
    mark: int = 6_000_000
    """Physical position of the reference mark."""
    power_up: int = 4_000_000
    """Physical position at power-up."""
    power_up_zero: int = 1_234_567
    """Sensor zero at power-up: the reading is ``physical - zero`` until a reference is found."""
    reference_s: float = 1.5
    """Emulated seconds a reference search takes, wherever it starts."""
    settle: int = 20
    """A closed-loop move ends within this many nm (µ°) of its target, uniformly at random."""
    accel: float = 0.0
    """Acceleration and deceleration, nm/s² (µ°/s²); 0: the set speed at once."""
    settle_s: float = 0.0
    """Closed-loop settling after arriving, s: the channel stays targeting (status 4) that long."""


SENSOR_TYPE = {"linear": 1, "rotary": 2, "gripper": 0}


class _Channel:
    def __init__(self, spec: ChannelSpec, now: float, rng: random.Random) -> None:
        self.spec = spec
        self.rng = rng
        self.power_up(now)

    def power_up(self, now: float) -> None:
        self.p = float(self.spec.power_up)
        self.zero = self.spec.power_up_zero
        self.known = False
        self.status = 0
        self.goal = self.p
        self.rate = 0.0
        self.hold_until = 0.0
        self.hold_ms = 0
        self.speed = 0
        self.limit: tuple[int, int] | None = None
        self.t = now
        self.ref_autozero = False
        self.calibrate_until = 0.0
        self.settle_until: float | None = None

    def reading(self) -> int:
        return round(self.p) - self.zero

    def advance(self, now: float) -> None:
        dt = max(0.0, now - self.t)
        self.t = now
        if self.status == 4 and self.settle_until is not None:
            if now >= self.settle_until:
                self.settle_until = None
                self._arrive(now)
            return
        if self.status in (4, 7, 8):
            step = self.rate * dt
            gap = self.goal - self.p
            if abs(gap) <= step:
                self.p = self.goal
                if self.status == 4:
                    self.p += self.rng.uniform(-self.spec.settle, self.spec.settle)
                    if self.spec.settle_s > 0:
                        self.settle_until = now + self.spec.settle_s
                        return
                if self.status == 7:
                    self.known = True
                    self.zero = round(self.spec.mark) if self.ref_autozero else 0
                self._arrive(now)
            else:
                self.p += math.copysign(step, gap)
            self._clamp()
        elif self.status == 3 and self.hold_ms != HOLD_FOREVER_MS and now >= self.hold_until:
            self.status = 0
        elif self.status == 6 and now >= self.calibrate_until:
            self.status = 0

    def _arrive(self, now: float) -> None:
        if self.hold_ms > 0:
            self.status = 3
            self.hold_until = now + self.hold_ms / 1000.0
        else:
            self.status = 0

    def _clamp(self) -> None:
        lo, hi = self.spec.travel
        if self.limit is not None:
            # The range limit is in sensor readings; the mechanics see it shifted by the zero.
            lo, hi = max(lo, self.limit[0] + self.zero), min(hi, self.limit[1] + self.zero)
        if self.p < lo or self.p > hi:
            self.p = min(max(self.p, lo), hi)
            self.status = 0

    def start(self, goal_reading: float, hold_ms: int, now: float) -> None:
        self.goal = goal_reading + self.zero
        self.hold_ms = hold_ms
        speed = float(self.speed or UNLIMITED_SPEED)
        self.rate = _mean_rate(abs(self.goal - self.p), speed, self.spec.accel)
        self.status = 4
        self.settle_until = None
        self.t = now


def _mean_rate(distance: float, speed: float, accel: float) -> float:
    """Mean speed of a move over ``distance`` with a trapezoidal (or triangular) profile.

    The emulator moves at this constant rate, so a move takes as long as the profile would.
    """
    if accel <= 0 or distance <= 0:
        return speed
    if distance >= speed**2 / accel:
        return distance / (distance / speed + speed / accel)
    return distance / (2.0 * math.sqrt(distance / accel))


class McsEmulator:
    """The MCS controller: feed it bytes, get reply bytes (one line per command line).

    Parameters
    ----------
    channels
        One spec per channel, indexed from 0.
    clock
        Emulated time (``RealClock`` or ``StepClock``).
    system_id
        Answered to ``GSI``.
    seed
        Seeds the settling error of the moves.
    """

    def __init__(
        self,
        channels: Sequence[ChannelSpec],
        clock: Clock,
        *,
        system_id: int = 3_118_211_345,
        seed: int = 0,
    ) -> None:
        self.clock = clock
        self.system_id = system_id
        self.channels = [
            _Channel(spec, clock.now(), random.Random(seed * 1000 + i))
            for i, spec in enumerate(channels)
        ]
        self.commands: list[str] = []
        self._buffer = b""
        self._overlong = False
        self._power_up()
        self._handlers: dict[str, tuple[int, bool, Callable[..., str]]] = {
            "GNC": (0, False, lambda: f":N{len(self.channels)}"),
            "GSI": (0, False, lambda: f":ID{self.system_id}"),
            "SCM": (1, False, self._scm),
            "R": (0, False, self._reset),
            "K": (1, False, self._keep_alive),
            "SSE": (1, False, self._sse),
            "GSE": (0, False, lambda: f":SE{self.sensor_mode}"),
            "GST": (1, True, lambda c: f":ST{c},{SENSOR_TYPE[self.channels[c].spec.kind]}"),
            "CS": (1, True, self._cs),
            "FRM": (4, True, self._frm),
            "GPPK": (1, True, lambda c: f":PPK{c},{int(self.channels[c].known)}"),
            "SP": (2, True, self._sp),
            "MPA": (3, True, self._mpa),
            "MPR": (3, True, self._mpr),
            "GP": (1, True, self._gp),
            "MAA": (4, True, self._maa),
            "MAR": (4, True, self._mar),
            "GA": (1, True, self._ga),
            "S": (1, True, self._stop),
            "GS": (1, True, lambda c: f":S{c},{9 if self.locked else self.channels[c].status}"),
            "SCLS": (2, True, self._scls),
            "GCLS": (1, True, lambda c: f":CLS{c},{self.channels[c].speed}"),
            "SPL": (3, True, self._spl),
            "GPL": (1, True, self._gpl),
            "SAL": (5, True, self._sal),
            "GAL": (1, True, self._gal),
            "MGOA": (3, True, self._mgoa),
            "GGO": (1, True, self._ggo),
        }

    def _power_up(self) -> None:
        now = self.clock.now()
        for ch in self.channels:
            ch.power_up(now)
        self.locked = False
        self.sensor_mode = 1
        self.keep_alive_ms = 0
        self.last_command_real = time.monotonic()

    def feed(self, data: bytes) -> list[tuple[bytes, bytes]]:
        """Take received bytes; return (request line, reply line) for each complete line.

        A line longer than ``MAX_LINE_BYTES`` is answered with the syntax error once and
        dropped up to its LF; an empty line (the driver's LF on opening the link) gets no reply.
        """
        self._buffer += data
        out = []
        while True:
            raw, eol, rest = self._buffer.partition(b"\n")
            if len(raw) > MAX_LINE_BYTES:
                if not self._overlong:
                    out.append((raw[:MAX_LINE_BYTES], b":E-1,1\n"))
                self._overlong = not eol
                self._buffer = rest
                continue
            if not eol:
                break
            self._buffer = rest
            if self._overlong:  # the tail of a line already answered
                self._overlong = False
                continue
            raw = raw.rstrip(b"\r")
            if raw:
                out.append((raw, (self.handle(raw.decode("ascii", "replace")) + "\n").encode()))
        return out

    def reset_input(self) -> None:
        """Forget a partly received line (a new client connected, or the old one went away)."""
        self._buffer = b""
        self._overlong = False

    def tick(self) -> None:
        """Advance motion and the keep-alive watchdog to the clock's time."""
        now = self.clock.now()
        # The watchdog supervises the link, so it runs on real time whatever the clock.
        silent_s = time.monotonic() - self.last_command_real
        if self.keep_alive_ms and silent_s > self.keep_alive_ms / 1000.0:
            for ch in self.channels:
                ch.advance(now)
                ch.status = 0
            self.locked = True
            self.keep_alive_ms = 0
        for ch in self.channels:
            ch.advance(now)

    def handle(self, line: str) -> str:
        """Answer one command line (without its LF)."""
        self.clock.on_command()
        self.tick()
        self.last_command_real = time.monotonic()
        self.commands.append(line)
        match = _COMMAND.match(line)
        if match is None:
            return ":E-1,1"
        name, raw = match.group(1), match.group(2)
        if name not in self._handlers:
            return ":E-1,2"
        nargs, per_channel, handler = self._handlers[name]
        texts = raw.split(",") if raw else []
        # Python refuses int() of more than 4300 digits; any number that long overflows anyway.
        if any(len(t) > 12 for t in texts):
            return f":E{int(texts[0]) if per_channel and len(texts[0]) <= 12 else -1},3"
        args = [int(v) for v in texts]
        ch = args[0] if per_channel and args else -1
        if any(abs(a) > INT32 for a in args):
            return f":E{ch},3"
        if len(args) < nargs:
            return f":E{ch},5"
        if len(args) > nargs:
            return f":E{ch},6"
        if per_channel and not 0 <= ch < len(self.channels):
            return ":E-1,7"
        try:
            return handler(*args)
        except Exception:
            # An emulator bug must not end the session: log it, answer as a refused command.
            _log.exception("MCS emulator: handler of %r failed", line)
            return f":E{ch},150"

    # --- system commands ---------------------------------------------------------------------

    def _scm(self, mode: int) -> str:
        return ":E-1,0" if mode == 0 else ":E-1,7"

    def _reset(self) -> str:
        self._power_up()
        return ":E-1,0"

    def _keep_alive(self, ms: int) -> str:
        if ms < 0:
            return ":E-1,7"
        self.keep_alive_ms = ms
        return ":E-1,0"

    def _sse(self, mode: int) -> str:
        if mode not in (0, 1, 2):
            return ":E-1,7"
        self.sensor_mode = mode
        return ":E-1,0"

    # --- channel commands --------------------------------------------------------------------

    def _check(self, c: int, kind: str, *, moves: bool = False, sensor: bool = True) -> str | None:
        spec = self.channels[c].spec
        if kind == "gripper" and spec.kind != "gripper":
            return f":E{c},145"
        if kind != "gripper" and spec.kind != kind:
            return f":E{c},143"
        if sensor and self.sensor_mode == 0:
            return f":E{c},140"
        if moves and self.locked:
            return f":E{c},146"
        return None

    def _cs(self, c: int) -> str:
        if (
            err := self._check(c, self.channels[c].spec.kind, moves=True, sensor=False)
        ) is not None:
            return err
        ch = self.channels[c]
        ch.status = 6
        ch.calibrate_until = self.clock.now() + 0.5
        return f":E{c},0"

    def _frm(self, c: int, direction: int, hold_ms: int, autozero: int) -> str:
        ch = self.channels[c]
        kind = ch.spec.kind
        if kind == "gripper":
            return f":E{c},145"
        if (err := self._check(c, kind, moves=True)) is not None:
            return err
        if not 0 <= direction <= 7 or autozero not in (0, 1) or not 0 <= hold_ms <= 60_000:
            return f":E{c},7"
        now = self.clock.now()
        ch.t = now
        ch.goal = float(ch.spec.mark)
        ch.rate = max(abs(ch.goal - ch.p), 1.0) / ch.spec.reference_s
        ch.hold_ms = hold_ms
        ch.ref_autozero = bool(autozero)
        ch.status = 7
        return f":E{c},0"

    def _sp(self, c: int, position: int) -> str:
        if (err := self._check(c, "linear")) is not None:
            return err
        ch = self.channels[c]
        ch.zero = round(ch.p) - position
        return f":E{c},0"

    def _move(self, c: int, kind: str, goal_reading: float, hold_ms: int) -> str:
        if (err := self._check(c, kind, moves=True)) is not None:
            return err
        if not 0 <= hold_ms <= HOLD_FOREVER_MS:
            return f":E{c},7"
        self.channels[c].start(goal_reading, hold_ms, self.clock.now())
        return f":E{c},0"

    def _mpa(self, c: int, position: int, hold_ms: int) -> str:
        return self._move(c, "linear", position, hold_ms)

    def _mpr(self, c: int, delta: int, hold_ms: int) -> str:
        ch = self.channels[c]
        base = ch.goal - ch.zero if ch.status == 4 else ch.reading()
        return self._move(c, "linear", base + delta, hold_ms)

    def _gp(self, c: int) -> str:
        if (err := self._check(c, "linear")) is not None:
            return err
        return f":P{c},{self.channels[c].reading()}"

    def _maa(self, c: int, angle: int, rev: int, hold_ms: int) -> str:
        if not 0 <= angle < UDEG_PER_REV:
            return f":E{c},7"
        return self._move(c, "rotary", angle + rev * UDEG_PER_REV, hold_ms)

    def _mar(self, c: int, angle: int, rev: int, hold_ms: int) -> str:
        ch = self.channels[c]
        return self._move(c, "rotary", ch.reading() + angle + rev * UDEG_PER_REV, hold_ms)

    def _ga(self, c: int) -> str:
        if (err := self._check(c, "rotary")) is not None:
            return err
        rev, angle = divmod(self.channels[c].reading(), UDEG_PER_REV)
        return f":A{c},{angle},{rev}"

    def _stop(self, c: int) -> str:
        ch = self.channels[c]
        ch.advance(self.clock.now())
        ch.status = 0
        return f":E{c},0"

    def _scls(self, c: int, speed: int) -> str:
        if not 0 <= speed <= MAX_SPEED:
            return f":E{c},7"
        self.channels[c].speed = speed
        return f":E{c},0"

    def _spl(self, c: int, lo: int, hi: int) -> str:
        if (err := self._check(c, "linear")) is not None:
            return err
        return self._set_limit(c, lo, hi)

    def _set_limit(self, c: int, lo: int, hi: int) -> str:
        ch = self.channels[c]
        if not ch.known:
            return f":E{c},148"
        if lo > hi:
            return f":E{c},7"
        ch.limit = None if lo == hi == 0 else (lo, hi)
        return f":E{c},0"

    def _gpl(self, c: int) -> str:
        if (err := self._check(c, "linear")) is not None:
            return err
        lo, hi = self.channels[c].limit or (0, 0)
        return f":PL{c},{lo},{hi}"

    def _sal(self, c: int, lo_a: int, lo_r: int, hi_a: int, hi_r: int) -> str:
        if (err := self._check(c, "rotary")) is not None:
            return err
        if not (0 <= lo_a < UDEG_PER_REV and 0 <= hi_a < UDEG_PER_REV):
            return f":E{c},7"
        return self._set_limit(c, lo_a + lo_r * UDEG_PER_REV, hi_a + hi_r * UDEG_PER_REV)

    def _gal(self, c: int) -> str:
        if (err := self._check(c, "rotary")) is not None:
            return err
        lo, hi = self.channels[c].limit or (0, 0)
        (lo_r, lo_a), (hi_r, hi_a) = divmod(lo, UDEG_PER_REV), divmod(hi, UDEG_PER_REV)
        return f":AL{c},{lo_a},{lo_r},{hi_a},{hi_r}"

    def _mgoa(self, c: int, opening: int, speed: int) -> str:
        if (err := self._check(c, "gripper", moves=True, sensor=False)) is not None:
            return err
        ch = self.channels[c]
        lo, hi = ch.spec.travel
        if not lo <= opening <= hi or not 0 < speed <= MAX_SPEED:
            return f":E{c},7"
        ch.zero = 0
        ch.speed = speed
        ch.start(opening, 0, self.clock.now())
        ch.status = 8
        return f":E{c},0"

    def _ggo(self, c: int) -> str:
        if (err := self._check(c, "gripper", sensor=False)) is not None:
            return err
        return f":GO{c},{round(self.channels[c].p)}"


def platform_channels() -> list[ChannelSpec]:
    """The simulated platform's 15 channels (layout in docs/rig.md).

    0-2 north x, y, z; 3-5 south; 6-8 west; 9-11 the N, S, W grippers; 12 the rotary stage;
    13-14 the xy stage.
    """
    linear = ChannelSpec()
    gripper = ChannelSpec(
        kind="gripper", travel=(0, 4095), mark=0, power_up=0, power_up_zero=0, settle=0
    )
    rotary = ChannelSpec(
        kind="rotary",
        travel=(-100 * UDEG_PER_REV, 100 * UDEG_PER_REV),
        mark=0,
        power_up=17_000_000,
        power_up_zero=5_000_000,
    )
    return [linear] * 9 + [gripper] * 3 + [rotary] + [linear] * 2
