"""Move lines or fixed-size frames over a pyserial port, one command at a time, logging all traffic.

The transport owns bytes and time: a bounded timeout on every read, an overall deadline per
command, a lock so that one command is in flight at a time, and a timestamped record of every
exchange. Drivers own the command words.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Sequence
from datetime import UTC, datetime
from pathlib import Path

import serial

from rig.errors import DeviceTimeout, ProtocolError, TransportError

_log = logging.getLogger("fiberbond.rig.transport")

MAX_LINE_BYTES = 256


class TrafficLog:
    """Timestamped record of every exchange, one line per direction, kept in memory and on disk.

    Lines read ``<UTC time> <device> <dir> <text>`` with ``->`` host to device, ``<-`` device
    to host and ``!!`` for what did not come (timeouts, discarded stale bytes).
    """

    def __init__(self, path: str | Path | None = None) -> None:
        self.path = None if path is None else Path(path)
        self.lines: list[str] = []
        self._lock = threading.Lock()
        self._file = None if self.path is None else self.path.open("a", encoding="utf-8")

    def record(self, device: str, direction: str, text: str) -> None:
        """Append one line for ``device`` in ``direction`` (``->``, ``<-`` or ``!!``)."""
        stamp = datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%S.%fZ")
        line = f"{stamp} {device:<8} {direction} {text}"
        with self._lock:
            self.lines.append(line)
            if self._file is not None:
                self._file.write(line + "\n")
                self._file.flush()

    def close(self) -> None:
        """Close the file, if any; the in-memory lines stay."""
        with self._lock:
            if self._file is not None:
                self._file.close()
                self._file = None


class Transport:
    """A serial link carrying one command (and its reply) at a time.

    Parameters
    ----------
    port
        A port name (``/dev/ttyUSB0``), any pyserial URL (``socket://host:port``,
        ``spy://...``, ``loop://``) or an already open ``serial.SerialBase``.
    name
        Device name used in the traffic log.
    baudrate
        Baud rate when the transport opens the port itself.
    read_timeout_s
        Bound of every single read, seconds.
    deadline_s
        Overall time allowed for one command and its complete reply, seconds.
    traffic
        Where to record the exchanges; a fresh in-memory log when None.
    """

    def __init__(
        self,
        port: str | serial.SerialBase,
        *,
        name: str = "device",
        baudrate: int = 9600,
        read_timeout_s: float = 0.1,
        deadline_s: float = 1.0,
        traffic: TrafficLog | None = None,
    ) -> None:
        if read_timeout_s <= 0 or deadline_s <= 0:
            raise ValueError("read_timeout_s and deadline_s must be positive")
        if isinstance(port, serial.SerialBase):
            self._serial = port
            self._owns = False
        else:
            try:
                self._serial = serial.serial_for_url(
                    port, baudrate=baudrate, timeout=read_timeout_s, write_timeout=deadline_s
                )
            except (serial.SerialException, ValueError) as exc:
                raise TransportError(f"{name}: cannot open {port!r}: {exc}") from exc
            self._owns = True
        self._serial.timeout = read_timeout_s
        self.name = name
        self.read_timeout_s = read_timeout_s
        self.deadline_s = deadline_s
        self.traffic = TrafficLog() if traffic is None else traffic
        self._lock = threading.Lock()
        # Held only while bytes are written, so that a stop burst never interleaves with the
        # bytes of another thread's command.
        self._write_lock = threading.RLock()
        self._troubled = False

    def mark_troubled(self) -> None:
        """Tell the transport its last reply was unusable (garbled): drain before the next."""
        self._troubled = True

    def exchange_line(self, line: str, *, eol: bytes = b"\n", urgent: bool = False) -> str:
        """Send ``line`` + ``eol`` and return the reply line without its ``eol``.

        After a failed exchange the next one first drains the line for one deadline, so that a
        late reply is not taken for its answer; ``urgent`` (stop commands) skips that wait.

        Raises
        ------
        DeviceTimeout
            No complete reply within ``deadline_s``.
        ProtocolError
            A reply longer than ``MAX_LINE_BYTES`` or not ASCII.
        """
        with self._lock:
            self._discard_stale(drain=not urgent)
            deadline = time.monotonic() + self.deadline_s
            self._write(line.encode("ascii") + eol, line)
            raw = self._read(deadline, lambda buf: eol in buf, what=line)
            reply, _, extra = raw.partition(eol)
            if extra:
                self.traffic.record(self.name, "!!", f"extra bytes after reply: {extra!r}")
            try:
                text = reply.decode("ascii")
            except UnicodeDecodeError:
                self._troubled = True
                self.traffic.record(self.name, "<-", repr(reply))
                raise ProtocolError(f"{self.name}: non-ASCII reply {reply!r} to {line!r}") from None
            self.traffic.record(self.name, "<-", text)
            return text

    def burst_lines(
        self, lines: Sequence[str], *, eol: bytes = b"\n", lock_wait_s: float = 0.02
    ) -> list[str]:
        """Send every line at once, then return the reply lines that come within one deadline.

        For stop commands: nothing waits between the lines, so all of them reach the wire
        within milliseconds even when the device is silent, and the whole call takes at most
        ``deadline_s`` (plus ``lock_wait_s``). Collection ends early once one reply per line
        has come. If another thread's command holds the link for longer than ``lock_wait_s``,
        the lines are written anyway (a reply that thread reads is then lost to this call).
        """
        start = time.monotonic()
        deadline = start + self.deadline_s
        held = self._lock.acquire(timeout=lock_wait_s)
        try:
            if held:
                self._discard_stale(drain=False)
            data = b"".join(line.encode("ascii") + eol for line in lines)
            with self._write_lock:
                for line in lines:
                    self.traffic.record(self.name, "->", line)
                self._write(data, f"{len(lines)} lines", record=False)
            if not held:
                held = self._lock.acquire(timeout=max(deadline - time.monotonic(), 0.0))
                if not held:
                    self.traffic.record(self.name, "!!", "link busy: no reply collected")
                    return []
            replies: list[str] = []
            buf = bytearray()
            while len(replies) < len(lines) and (remaining := deadline - time.monotonic()) > 0:
                try:
                    self._serial.timeout = min(self.read_timeout_s, remaining)
                    waiting = self._serial.in_waiting  # type: ignore[attr-defined]
                    buf += self._serial.read(max(1, min(waiting, 256)))
                except serial.SerialException as exc:
                    raise TransportError(f"{self.name}: read failed: {exc}") from exc
                while eol in buf:
                    raw, _, rest = bytes(buf).partition(eol)
                    buf = bytearray(rest)
                    text = raw.decode("ascii", "replace")
                    self.traffic.record(self.name, "<-", text)
                    replies.append(text)
                if len(buf) > MAX_LINE_BYTES:
                    self.traffic.record(self.name, "<-", repr(bytes(buf)))
                    buf.clear()
            if len(replies) < len(lines):
                self._troubled = True
                self.traffic.record(
                    self.name, "!!", f"{len(lines) - len(replies)} of {len(lines)} unanswered"
                )
            return replies
        finally:
            if held:
                self._lock.release()

    def clear_line(self, eol: bytes = b"\n") -> None:
        """Send a bare line terminator and drop what answers within one read timeout.

        A half line left in the device's input by an earlier client (a killed process) would
        otherwise be prefixed to this client's first command.
        """
        with self._lock:
            self._write(eol, "(line terminator)")
            end = time.monotonic() + self.read_timeout_s
            stale = b""
            try:
                while (remaining := end - time.monotonic()) > 0:
                    self._serial.timeout = remaining
                    stale += self._serial.read(256)
            except serial.SerialException as exc:
                raise TransportError(f"{self.name}: read failed: {exc}") from exc
            if stale:
                self.traffic.record(self.name, "!!", f"discarded stale bytes {stale!r}")

    def exchange_frame(
        self,
        frame: bytes,
        reply_size: int,
        *,
        note: str = "",
        reply_note: Callable[[bytes], str] | None = None,
    ) -> bytes:
        """Send a binary ``frame`` and return the next ``reply_size`` bytes.

        ``note`` describes the frame and ``reply_note(reply)`` the reply, in the traffic log
        beside the hex bytes.
        """
        with self._lock:
            self._discard_stale()
            deadline = time.monotonic() + self.deadline_s
            self._write(frame, frame.hex(" ") + (f"  ({note})" if note else ""))
            raw = self._read(deadline, lambda buf: len(buf) >= reply_size, what=frame.hex(" "))
            reply, extra = raw[:reply_size], raw[reply_size:]
            if extra:
                self.traffic.record(self.name, "!!", f"extra bytes after reply: {extra.hex(' ')}")
            shown = reply.hex(" ") + (f"  ({reply_note(reply)})" if reply_note else "")
            self.traffic.record(self.name, "<-", shown)
            return reply

    def close(self) -> None:
        """Close the port if this transport opened it."""
        if self._owns:
            self._serial.close()

    def __enter__(self) -> Transport:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _discard_stale(self, *, drain: bool = True) -> None:
        # A late reply to an earlier command must never be read as the answer to this one:
        # drop what is waiting and, after a failed exchange, what arrives for one more deadline.
        stale = b""
        try:
            if self._troubled and drain:
                end = time.monotonic() + self.deadline_s
                while (remaining := end - time.monotonic()) > 0:
                    self._serial.timeout = min(self.read_timeout_s, remaining)
                    stale += self._serial.read(64)
                self._troubled = False
            waiting = self._serial.in_waiting  # type: ignore[attr-defined]
            stale += self._serial.read(waiting) if waiting else b""
        except serial.SerialException as exc:
            raise TransportError(f"{self.name}: port failed: {exc}") from exc
        if stale:
            self.traffic.record(self.name, "!!", f"discarded stale bytes {stale!r}")

    def _write(self, data: bytes, shown: str, *, record: bool = True) -> None:
        try:
            with self._write_lock:
                if record:
                    self.traffic.record(self.name, "->", shown)
                self._serial.write(data)
                self._serial.flush()
        except serial.SerialTimeoutException as exc:
            raise DeviceTimeout(f"{self.name}: write of {shown!r} timed out") from exc
        except serial.SerialException as exc:
            raise TransportError(f"{self.name}: write of {shown!r} failed: {exc}") from exc

    def _read(self, deadline: float, complete: Callable[[bytes], bool], *, what: str) -> bytes:
        buf = bytearray()
        while not complete(bytes(buf)):
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                self._troubled = True
                self.traffic.record(self.name, "!!", f"timeout, got {bytes(buf)!r}")
                raise DeviceTimeout(
                    f"{self.name}: no complete reply to {what!r} within {self.deadline_s} s"
                    f" (got {bytes(buf)!r})"
                )
            if len(buf) > MAX_LINE_BYTES:
                self._troubled = True
                self.traffic.record(self.name, "<-", repr(bytes(buf)))
                raise ProtocolError(f"{self.name}: reply to {what!r} too long: {bytes(buf)!r}")
            try:
                self._serial.timeout = min(self.read_timeout_s, remaining)
                waiting = self._serial.in_waiting  # type: ignore[attr-defined]
                chunk = self._serial.read(max(1, min(waiting, 64)))
            except serial.SerialException as exc:
                raise TransportError(f"{self.name}: read failed: {exc}") from exc
            buf += chunk
        _log.debug("%s: %r -> %r", self.name, what, bytes(buf))
        return bytes(buf)
