"""Emulator clocks: real (optionally scaled) time, or a virtual clock stepped per command."""

from __future__ import annotations

import threading
import time


class RealClock:
    """Monotonic time since creation, multiplied by ``scale`` (2.0 runs motion twice as fast)."""

    def __init__(self, scale: float = 1.0) -> None:
        self.scale = scale
        self._t0 = time.monotonic()

    def now(self) -> float:
        """Emulated seconds."""
        return (time.monotonic() - self._t0) * self.scale

    def on_command(self) -> None:
        """Real time needs no nudge when a command arrives."""


class StepClock:
    """Virtual time that advances by ``step_s`` at every command received, and only then.

    Motion then depends on the number of commands, not on the host's speed, so simulations and
    seeded tests are reproducible and take no real waiting.
    """

    def __init__(self, step_s: float = 0.01) -> None:
        self.step_s = step_s
        self._t = 0.0
        self._lock = threading.Lock()

    def now(self) -> float:
        """Emulated seconds."""
        with self._lock:
            return self._t

    def on_command(self) -> None:
        """Advance by one step."""
        with self._lock:
            self._t += self.step_s

    def advance(self, seconds: float) -> None:
        """Let ``seconds`` pass that no command marks (a camera exposure, a computation)."""
        if seconds < 0:
            raise ValueError(f"time cannot go back: {seconds} s")
        with self._lock:
            self._t += seconds
