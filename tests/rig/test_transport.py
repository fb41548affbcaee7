"""Transport: bounded reads, per-command deadlines, one command in flight, readable traffic log."""

from __future__ import annotations

import os
import re
import threading
import time
import tty

import pytest
import serial

from rig.errors import DeviceTimeout, ProtocolError
from rig.mcs import McsController
from rig.transport import TrafficLog, Transport

STAMP = r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{6}Z"


def test_loopback_exchange_is_logged_with_time_and_direction(tmp_path):
    log = TrafficLog(tmp_path / "traffic.log")
    with Transport("loop://", name="loop", traffic=log) as t:
        assert t.exchange_line(":GNC") == ":GNC"
    log.close()
    lines = (tmp_path / "traffic.log").read_text().splitlines()
    assert len(lines) == 2
    assert re.fullmatch(STAMP + r" loop\s+-> :GNC", lines[0])
    assert re.fullmatch(STAMP + r" loop\s+<- :GNC", lines[1])


def test_silent_device_times_out_within_the_deadline(mcs_server):
    mcs_server.mute = True
    with Transport(mcs_server.url, read_timeout_s=0.05, deadline_s=0.25) as t:
        start = time.monotonic()
        with pytest.raises(DeviceTimeout):
            t.exchange_line(":GNC")
        assert 0.25 <= time.monotonic() - start < 0.55
    assert t.traffic.lines[-1].split()[2] == "!!"


def test_trickling_bytes_do_not_extend_the_deadline():
    master, slave = os.openpty()
    tty.setraw(slave)
    stop = threading.Event()

    def trickle() -> None:
        while not stop.is_set():
            os.write(master, b"x")
            time.sleep(0.02)

    thread = threading.Thread(target=trickle, daemon=True)
    thread.start()
    try:
        port = serial.Serial(os.ttyname(slave))
        with Transport(port, read_timeout_s=0.05, deadline_s=0.3) as t:
            start = time.monotonic()
            with pytest.raises(DeviceTimeout):
                t.exchange_line(":GNC")
            assert time.monotonic() - start < 0.6
        port.close()
    finally:
        stop.set()
        thread.join()
        os.close(master)
        os.close(slave)


def test_garbage_reply_is_a_protocol_error(mcs_server):
    mcs_server.garble = True
    with Transport(mcs_server.url, read_timeout_s=0.05, deadline_s=0.3) as t:
        start = time.monotonic()
        with pytest.raises(ProtocolError):
            McsController(t).num_channels()
        assert time.monotonic() - start < 0.5


def test_non_ascii_reply_is_a_protocol_error():
    master, slave = os.openpty()
    tty.setraw(slave)

    def answer() -> None:
        os.read(master, 64)
        os.write(master, b"\xff\xfe\n")

    thread = threading.Thread(target=answer, daemon=True)
    thread.start()
    try:
        port = serial.Serial(os.ttyname(slave))
        with Transport(port, read_timeout_s=0.05, deadline_s=0.3) as t:
            with pytest.raises(ProtocolError):
                t.exchange_line(":GNC")
        port.close()
    finally:
        thread.join()
        os.close(master)
        os.close(slave)


def test_stale_bytes_are_discarded_before_a_command(mcs_server, mcs_emulator):
    with Transport(mcs_server.url, read_timeout_s=0.05, deadline_s=0.3) as t:
        mcs_server._outbox.append((0.0, b":P0,999\n"))
        for _ in range(200):  # until the late reply is waiting at the port, however loaded
            if t._serial.in_waiting >= len(b":P0,999\n"):  # type: ignore[attr-defined]
                break
            time.sleep(0.01)
        assert t.exchange_line(":GNC") == ":N15"
    assert any("discarded stale" in line for line in t.traffic.lines)


def test_one_command_in_flight_across_threads(mcs_server):
    errors: list[str] = []
    with Transport(mcs_server.url, read_timeout_s=0.05, deadline_s=0.5) as t:

        def worker(ch: int) -> None:
            for _ in range(40):
                reply = t.exchange_line(f":GPPK{ch}")
                if reply != f":PPK{ch},0":
                    errors.append(reply)

        threads = [threading.Thread(target=worker, args=(ch,)) for ch in range(4)]
        for th in threads:
            th.start()
        for th in threads:
            th.join()
    assert errors == []
    assert len(t.traffic.lines) == 4 * 40 * 2


# pyserial's spy:// never closes its dump file (a pyserial limitation, not ours).
@pytest.mark.filterwarnings(
    "ignore::ResourceWarning", "ignore::pytest.PytestUnraisableExceptionWarning"
)
def test_spy_url_dumps_the_traffic(mcs_server, tmp_path):
    dump = tmp_path / "spy.txt"
    with Transport(f"spy://{mcs_server.url}?file={dump}", read_timeout_s=0.05) as t:
        assert t.exchange_line(":GNC") == ":N15"
    text = dump.read_text()
    assert "3A 47 4E 43 0A" in text and "RX" in text  # ":GNC\n" out, the reply in
