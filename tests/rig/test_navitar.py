"""Navitar register protocol, emulator pairs over a real pty, zoom driver and zoom table."""

from __future__ import annotations

import os
import select
import threading
import time
import tty
from pathlib import Path

import pytest
import serial
from hypothesis import given
from hypothesis import strategies as st

from rig.emulate.clock import RealClock
from rig.emulate.navitar import NavitarEmulator
from rig.emulate.serve import EmulatorServer
from rig.errors import DeviceTimeout, ProtocolError, SoftLimitError, ZoomMismatchError
from rig.navitar import (
    NavitarController,
    NavitarZoom,
    Register,
    ZoomTable,
    check_calibration_zoom,
    decode_frame,
    encode_frame,
    register_for,
)
from rig.transport import Transport
from tests.rig.conftest import check_pairs

TABLE = ZoomTable((0, 5000, 12000, 20000, 30000, 45000), (0.58, 1.0, 1.8, 2.9, 4.6, 7.0))


def test_frames_by_hand():
    # 0xff + 0x12 = 0x111; the checksum makes the sum 0x200.
    assert encode_frame(0x12) == bytes.fromhex("ff 12 00 00 00 00 ef")
    # 1000 = 0x03e8 little-endian; 0xff + 0x90 + 0xe8 + 0x03 = 0x27a -> 0x86.
    assert encode_frame(0x10, 1000, write=True) == bytes.fromhex("ff 90 e8 03 00 00 86")
    # 12345 = 0x3039; 0xff + 0x12 + 0x39 + 0x30 = 0x17a -> 0x86.
    assert decode_frame(bytes.fromhex("ff 12 39 30 00 00 86")) == (0x12, 12345, False)
    assert register_for(Register.CURRENT, 2) == 0x22
    assert register_for(Register.PRODUCT_ID, 2) == 0x01


@given(st.integers(0, 0x7F), st.integers(-(2**31), 2**31 - 1), st.booleans())
def test_frames_sum_to_zero_and_round_trip(register, value, write):
    frame = encode_frame(register, value, write=write)
    assert len(frame) == 7 and sum(frame) % 256 == 0
    assert decode_frame(frame) == (register, value, write)


def test_bad_frames_are_refused():
    good = bytearray(encode_frame(0x12))
    good[6] ^= 1
    with pytest.raises(ProtocolError):
        decode_frame(bytes(good))
    with pytest.raises(ProtocolError):
        decode_frame(b"\x00" * 7)


@pytest.mark.parametrize("link", ["pty", "tcp"])
def test_pairs_and_resync_after_a_bad_checksum(link):
    emulator = NavitarEmulator(RealClock())
    start = EmulatorServer.on_pty if link == "pty" else EmulatorServer.on_tcp
    with start(emulator) as server:
        port = serial.serial_for_url(server.url)
        bad = bytes.fromhex("ff 12 00 00 00 00 00")
        check_pairs(
            port,
            [
                (encode_frame(0x01), encode_frame(0x01, 0x4001)),
                (encode_frame(0x12), encode_frame(0x12, 12345)),
                (bad + encode_frame(0x1C), encode_frame(0x1C, 45000)),
                (encode_frame(0x14), encode_frame(0x14, 0)),
                (encode_frame(0x10, 20000, write=True), encode_frame(0x10, 20000)),
                (encode_frame(0x14), encode_frame(0x14, 4)),
                (encode_frame(0x13, 2, write=True), encode_frame(0x13, 2)),
                (encode_frame(0x14), encode_frame(0x14, 0)),
            ],
        )
        port.close()


@pytest.fixture
def zoom():
    with EmulatorServer.on_pty(NavitarEmulator(RealClock(scale=4.0))) as server:
        transport = Transport(server.url, name="navitar", read_timeout_s=0.05, deadline_s=0.3)
        yield NavitarZoom(NavitarController(transport, poll_interval_s=0.002), TABLE), server
        transport.close()


def test_zoom_homes_and_sets_magnification(zoom):
    z, _ = zoom
    assert z.controller.product_id() == 0x4001
    z.home()
    status = z.controller.status()
    assert z.controller.position() == 0 and status.on_home and status.idle
    assert z.set_magnification(2.0) == pytest.approx(2.0, abs=1e-3)
    assert z.controller.position() == round(12000 + (2.0 - 1.8) / (2.9 - 1.8) * 8000)
    assert z.set_magnification(7.0) == pytest.approx(7.0)
    assert z.controller.status().on_limit


def test_zoom_outside_the_table_is_refused_before_sending(zoom):
    z, _ = zoom
    sent = len(z.controller.transport.traffic.lines)
    with pytest.raises(SoftLimitError):
        z.set_magnification(7.5)
    assert len(z.controller.transport.traffic.lines) == sent


@pytest.mark.parametrize(("kind", "error"), [("mute", DeviceTimeout), ("garble", ProtocolError)])
def test_silent_or_garbage_controller(zoom, kind, error):
    z, server = zoom
    setattr(server, kind, True)
    start = time.monotonic()
    with pytest.raises(error):
        z.magnification()
    assert time.monotonic() - start < 0.3 + 0.3


def test_zoom_table():
    assert TABLE.to_magnification(0) == 0.58
    assert TABLE.to_magnification(8500) == pytest.approx(1.4)
    assert TABLE.to_magnification(99999) == 7.0
    for m in (0.58, 1.234, 4.6, 6.99):
        assert TABLE.to_magnification(TABLE.to_counts(m)) == pytest.approx(m, abs=1e-3)
    with pytest.raises(ValueError, match="increase"):
        ZoomTable((0, 10, 5), (1.0, 2.0, 3.0))
    with pytest.raises(ValueError, match=r"0\.58"):
        ZoomTable((0, 10), (0.5, 2.0))


def test_calibration_at_another_zoom_is_refused():
    check_calibration_zoom(2.0, 2.01)
    with pytest.raises(ZoomMismatchError, match="2X"):
        check_calibration_zoom(2.0, 3.0)
    with pytest.raises(ZoomMismatchError, match="no zoom"):
        check_calibration_zoom(None, 2.0)


def _doc_transcript() -> list[tuple[bytes, bytes]]:
    """The (request, reply) frames of the transcript in docs/rig-protocol.md."""
    text = (Path(__file__).resolve().parents[2] / "docs" / "rig-protocol.md").read_text("utf-8")
    block = text.split("### Transcript", 1)[1].split("```text\n", 1)[1].split("```", 1)[0]
    frames = [(line[:2], bytes.fromhex(line[3:23])) for line in block.splitlines()]
    assert [d for d, _ in frames] == ["->", "<-"] * (len(frames) // 2)
    return [(frames[i][1], frames[i + 1][1]) for i in range(0, len(frames), 2)]


class _Replay:
    """A pseudo-terminal that answers each expected request with its reply, in order."""

    def __init__(self, pairs: list[tuple[bytes, bytes]]) -> None:
        self.pairs = list(pairs)
        self.mismatch: str | None = None
        self.master, slave = os.openpty()
        tty.setraw(slave)
        self.slave = slave
        self.path = os.ttyname(slave)
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while self.pairs and self.mismatch is None:
            request, reply = self.pairs[0]
            got = b""
            while len(got) < len(request):
                ready, _, _ = select.select([self.master], [], [], 2.0)
                if not ready:
                    self.mismatch = f"expected {request.hex(' ')}, got only {got.hex(' ')}"
                    return
                got += os.read(self.master, len(request) - len(got))
            if got != request:
                self.mismatch = f"expected {request.hex(' ')}, got {got.hex(' ')}"
                return
            self.pairs.pop(0)
            os.write(self.master, reply)

    def close(self) -> None:
        self._thread.join(timeout=3.0)
        os.close(self.master)
        os.close(self.slave)


def test_driver_against_the_documented_byte_transcript():
    replay = _Replay(_doc_transcript())
    try:
        transport = Transport(replay.path, name="navitar", read_timeout_s=0.05, deadline_s=1.0)
        z = NavitarZoom(NavitarController(transport, poll_interval_s=0.0), TABLE)
        assert z.controller.product_id() == 0x4001
        z.home()
        assert z.set_magnification(2.0) == pytest.approx(2.0, abs=1e-3)
        assert z.controller.write(Register.INCREMENT, -100) == -100
        transport.close()
    finally:
        replay.close()
    assert replay.mismatch is None, replay.mismatch
    assert replay.pairs == [], f"{len(replay.pairs)} transcript frames never requested"
