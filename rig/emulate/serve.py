"""Serve an emulated device on a pseudo-terminal or a TCP port from a background thread.

A device is anything with ``feed(bytes) -> [(request, reply), ...]``, ``tick()`` and
``reset_input()`` (forget a partly received request: called for every new connection). Replies
can pass through a seeded ``FaultInjector`` that drops, delays or corrupts them.
"""

from __future__ import annotations

import logging
import os
import random
import select
import socket
import threading
import time
import tty
from dataclasses import dataclass, field
from typing import Protocol

_log = logging.getLogger("fiberbond.rig.emulate")

TICK_S = 0.002


class Device(Protocol):
    """What a served device provides."""

    def feed(self, data: bytes) -> list[tuple[bytes, bytes]]: ...

    def tick(self) -> None: ...

    def reset_input(self) -> None: ...


@dataclass
class Fault:
    """One reply the injector did not deliver intact."""

    request: bytes
    reply: bytes
    kind: str  # "drop", "delay" or "corrupt"
    sent: bytes | None  # what went out instead (None when dropped)


@dataclass
class FaultInjector:
    """Drop, delay or corrupt replies at random with the given probabilities (seeded).

    Corruption replaces one byte of the reply with a byte that cannot occur in a valid reply
    (so the link is garbled, not silently wrong) or truncates it before its terminator.
    """

    seed: int
    p_drop: float = 0.0
    p_delay: float = 0.0
    p_corrupt: float = 0.0
    delay_s: float = 0.5
    faults: list[Fault] = field(default_factory=list)
    delivered: list[tuple[bytes, bytes]] = field(default_factory=list)
    outcomes: list[tuple[bytes, str]] = field(default_factory=list)
    """Every request in order with what happened to its reply: ok, drop, delay or corrupt."""

    def __post_init__(self) -> None:
        self._rng = random.Random(self.seed)

    def apply(self, request: bytes, reply: bytes) -> tuple[float, bytes | None]:
        """Return (delay in seconds, bytes to send or None) for one reply."""
        delay, sent = self._decide(request, reply)
        self.outcomes.append((request, self.faults[-1].kind if sent != reply or delay else "ok"))
        return delay, sent

    def _decide(self, request: bytes, reply: bytes) -> tuple[float, bytes | None]:
        u = self._rng.random()
        if u < self.p_drop:
            self.faults.append(Fault(request, reply, "drop", None))
            return 0.0, None
        u -= self.p_drop
        if u < self.p_delay:
            self.faults.append(Fault(request, reply, "delay", reply))
            return self.delay_s, reply
        u -= self.p_delay
        if u < self.p_corrupt:
            body = bytearray(reply)
            if self._rng.random() < 0.5 and len(body) > 2:
                sent = bytes(body[: self._rng.randrange(1, len(body) - 1)])
            else:
                body[self._rng.randrange(0, max(1, len(body) - 1))] = self._rng.choice(b"#?*~\x00")
                sent = bytes(body)
            self.faults.append(Fault(request, reply, "corrupt", sent))
            return 0.0, sent
        self.delivered.append((request, reply))
        return 0.0, reply


class EmulatorServer:
    """Run ``device`` behind a pty (``.path``) or a TCP port (``.address``) until ``stop()``."""

    def __init__(self, device: Device, *, faults: FaultInjector | None = None) -> None:
        self.device = device
        self.faults = faults
        self.path: str | None = None
        self.address: tuple[str, int] | None = None
        self.mute = False
        """When True, requests are processed but no reply is sent (a silent device)."""
        self.garble = False
        """When True, every reply is replaced by garbage."""
        self.mute_after: int | None = None
        """Fall silent (set ``mute``) once this many more requests have been answered."""
        self.received: list[tuple[float, bytes]] = []
        """Every chunk of bytes received, with its arrival time (``time.time()``, comparable with
        the UTC stamps of a ``TrafficLog``)."""
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._outbox: list[tuple[float, bytes]] = []
        self._master: int | None = None
        self._slave: int | None = None
        self._listener: socket.socket | None = None

    @classmethod
    def on_pty(cls, device: Device, *, faults: FaultInjector | None = None) -> EmulatorServer:
        """Start serving on a new pseudo-terminal; its path is ``.path``."""
        server = cls(device, faults=faults)
        master, slave = os.openpty()
        # Raw mode: no echo, no LF -> CRLF translation, binary frames pass untouched.
        tty.setraw(slave)
        server._master, server._slave = master, slave
        server.path = os.ttyname(slave)
        server._start(server._serve_pty)
        return server

    @classmethod
    def on_tcp(
        cls, device: Device, host: str = "127.0.0.1", port: int = 0, *, faults=None
    ) -> EmulatorServer:
        """Start serving on a TCP port (0 picks a free one); its address is ``.address``."""
        server = cls(device, faults=faults)
        listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        listener.bind((host, port))
        listener.listen(1)
        server._listener = listener
        server.address = listener.getsockname()[:2]
        server._start(server._serve_tcp)
        return server

    @property
    def url(self) -> str:
        """A pyserial URL (or device path) a client opens."""
        if self.path is not None:
            return self.path
        if self.address is None:
            raise RuntimeError("the server was not started with on_pty or on_tcp")
        return f"socket://{self.address[0]}:{self.address[1]}"

    def stop(self) -> None:
        """Stop serving and release the pty or socket."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        for fd in (self._master, self._slave):
            if fd is not None:
                os.close(fd)
        self._master = self._slave = None
        if self._listener is not None:
            self._listener.close()

    def __enter__(self) -> EmulatorServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _start(self, target) -> None:
        self._thread = threading.Thread(target=target, name="emulator", daemon=True)
        self._thread.start()

    def _process(self, data: bytes) -> None:
        now = time.monotonic()
        self.received.append((time.time(), data))
        try:
            exchanges = self.device.feed(data)
        except Exception:
            # A device bug must not end the serving loop: drop the input, keep serving.
            _log.exception("emulated device failed on %r", data[:64])
            self.device.reset_input()
            return
        for request, reply in exchanges:
            if self.mute_after is not None:
                self.mute_after -= 1
                self.mute = self.mute or self.mute_after < 0
            if self.mute:
                continue
            if self.garble:
                self._outbox.append((now, b"\x15garbage?" + reply[::-1]))
                continue
            delay, sent = (0.0, reply) if self.faults is None else self.faults.apply(request, reply)
            if sent is not None:
                self._outbox.append((now + delay, sent))
        self._outbox.sort(key=lambda item: item[0])

    def _tick(self) -> None:
        try:
            self.device.tick()
        except Exception:
            _log.exception("emulated device failed to advance")

    def _due(self) -> bytes:
        now = time.monotonic()
        out = b""
        while self._outbox and self._outbox[0][0] <= now:
            out += self._outbox.pop(0)[1]
        return out

    def _serve_pty(self) -> None:
        master = self._master
        assert master is not None
        while not self._stop.is_set():
            readable, _, _ = select.select([master], [], [], TICK_S)
            if readable:
                try:
                    data = os.read(master, 4096)
                except OSError:
                    # No client has the slave open (EIO): the next one starts afresh.
                    self.device.reset_input()
                    time.sleep(TICK_S)
                    continue
                self._process(data)
            self._tick()
            out = self._due()
            if out:
                os.write(master, out)

    def _serve_tcp(self) -> None:
        listener = self._listener
        assert listener is not None
        while not self._stop.is_set():
            readable, _, _ = select.select([listener], [], [], 0.05)
            if not readable:
                self._tick()
                continue
            conn, _ = listener.accept()
            self.device.reset_input()
            with conn:
                self._serve_connection(conn)

    def _serve_connection(self, conn: socket.socket) -> None:
        while not self._stop.is_set():
            readable, _, _ = select.select([conn], [], [], TICK_S)
            if readable:
                try:
                    data = conn.recv(4096)
                except OSError:
                    return
                if not data:
                    return
                self._process(data)
            self._tick()
            out = self._due()
            if out:
                try:
                    conn.sendall(out)
                except OSError:
                    return
