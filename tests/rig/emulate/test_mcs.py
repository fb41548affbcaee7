"""MCS emulator protocol as (command, reply) pairs over a real pty and over TCP."""

from __future__ import annotations

import dataclasses
import os
import socket
import subprocess
import sys
import time

import pytest
import serial

from rig.emulate.clock import RealClock, StepClock
from rig.emulate.mcs import McsEmulator, platform_channels
from rig.emulate.serve import EmulatorServer
from rig.mcs import McsController
from rig.transport import Transport
from tests.rig.conftest import check_pairs

# Channel 0 powers up at physical 4000000 nm with sensor zero 1234567; channel 12 (rotary) at
# 17000000 µ° with zero 5000000.
PAIRS = [
    (":GNC", ":N15"),
    (":GSI", ":ID3118211345"),
    (":SCM0", ":E-1,0"),
    (":GPPK0", ":PPK0,0"),
    (":GP0", f":P0,{4_000_000 - 1_234_567}"),
    (":SPL0,0,1000", ":E0,148"),
    (":GPL0", ":PL0,0,0"),
    (":GST0", ":ST0,1"),
    (":GST12", ":ST12,2"),
    (":GA12", ":A12,12000000,0"),
    (":GP12", ":E12,143"),
    (":MGOA0,10,10", ":E0,145"),
    (":MGOA9,4096,10", ":E9,7"),
    ("hello", ":E-1,1"),
    (":FOO1", ":E-1,2"),
    (":GP", ":E-1,5"),
    (":GP0,1", ":E0,6"),
    (":GP99", ":E-1,7"),
    (":MPA0,99999999999,0", ":E0,3"),
    (":SCLS0,100000001", ":E0,7"),
    (":SCLS0,250000", ":E0,0"),
    (":GCLS0", ":CLS0,250000"),
    (":GSE", ":SE1"),
    (":SSE0", ":E-1,0"),
    (":GP0", ":E0,140"),
    (":SSE1", ":E-1,0"),
    (":K0", ":E-1,0"),
    (":GS0", ":S0,0"),
    (":MPR0,1000,0", ":E0,0"),
    (":S0", ":E0,0"),
    (":GS0", ":S0,0"),
    (":R", ":E-1,0"),
    (":GCLS0", ":CLS0,0"),
]


def _pairs() -> list[tuple[bytes, bytes]]:
    return [(c.encode() + b"\n", r.encode() + b"\n") for c, r in PAIRS]


def test_pairs_over_a_pty():
    with EmulatorServer.on_pty(McsEmulator(platform_channels(), RealClock())) as server:
        port = serial.Serial(server.url)
        check_pairs(port, _pairs())
        port.close()


def test_pairs_over_tcp():
    with EmulatorServer.on_tcp(McsEmulator(platform_channels(), RealClock())) as server:
        port = serial.serial_for_url(server.url)
        check_pairs(port, _pairs())
        port.close()


def test_a_wrong_pair_fails():
    with EmulatorServer.on_pty(McsEmulator(platform_channels(), RealClock())) as server:
        port = serial.Serial(server.url)
        with pytest.raises(AssertionError):
            check_pairs(port, [(b":GNC\n", b":N14\n")])
        port.close()


def test_frm_status_goes_7_then_position_known():
    emulator = McsEmulator(platform_channels(), StepClock(0.01))
    with EmulatorServer.on_pty(emulator) as server:
        port = serial.Serial(server.url, timeout=1.0)
        check_pairs(port, [(b":FRM0,0,0,1\n", b":E0,0\n"), (b":GS0\n", b":S0,7\n")])
        # 1.5 emulated s at 10 ms per command: the search ends within 150 polls.
        for _ in range(160):
            port.write(b":GS0\n")
            if port.read_until(b"\n") == b":S0,0\n":
                break
        else:
            pytest.fail("the reference search never ended")
        assert 1.5 <= emulator.clock.now() <= 1.53
        check_pairs(port, [(b":GPPK0\n", b":PPK0,1\n"), (b":GP0\n", b":P0,0\n")])
        port.close()


@pytest.mark.parametrize("where", ["--pty", "--tcp"])
def test_command_line_emulator_prints_where_it_serves(where):
    args = [where] if where == "--pty" else [where, "127.0.0.1:0"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "rig.emulate", "mcs", *args],
        stdout=subprocess.PIPE,
        text=True,
        cwd=os.getcwd(),
    )
    try:
        assert proc.stdout is not None
        url = proc.stdout.readline().strip()
        port = serial.serial_for_url(url, timeout=1.0)
        port.write(b":GNC\n")
        assert port.read_until(b"\n") == b":N15\n"
        port.close()
    finally:
        proc.terminate()
        proc.wait(timeout=5)
        assert proc.stdout is not None
        proc.stdout.close()
    assert url.startswith("/dev/pts/" if where == "--pty" else "socket://127.0.0.1:")


def test_tcp_port_is_free_after_stop():
    server = EmulatorServer.on_tcp(McsEmulator(platform_channels(), RealClock()))
    host, port = server.address or ("", 0)
    server.stop()
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind((host, port))


def test_an_over_long_line_is_a_syntax_error_and_the_emulator_keeps_serving():
    with EmulatorServer.on_pty(McsEmulator(platform_channels(), RealClock())) as server:
        port = serial.Serial(server.url)
        check_pairs(
            port,
            [
                (b":GP" + b"9" * 100_000 + b"\n", b":E-1,1\n"),
                (b":GNC\n", b":N15\n"),
                (b":MPA0," + b"9" * 40 + b",0\n", b":E0,3\n"),
                (b":GP" + b"1" * 5000 + b"\n", b":E-1,1\n"),
                (b":GNC\n", b":N15\n"),
            ],
        )
        port.close()


class _Faulty:
    """A device whose request handling fails on ``boom`` (a bug in an emulator)."""

    def __init__(self) -> None:
        self.inner = McsEmulator(platform_channels(), RealClock())

    def feed(self, data: bytes) -> list[tuple[bytes, bytes]]:
        if b"boom" in data:
            raise ValueError("emulator bug")
        return self.inner.feed(data)

    def tick(self) -> None:
        self.inner.tick()

    def reset_input(self) -> None:
        self.inner.reset_input()


def test_a_failing_device_does_not_end_the_serving_loop():
    with EmulatorServer.on_tcp(_Faulty()) as server:
        port = serial.serial_for_url(server.url, timeout=1.0)
        port.write(b"boom\n")
        for _ in range(200):  # until the server has taken the bad request on its own
            if server.received:
                break
            time.sleep(0.01)
        check_pairs(port, [(b":GNC\n", b":N15\n")])
        port.close()


def test_a_half_line_of_a_disconnected_client_never_reaches_the_next():
    with EmulatorServer.on_tcp(McsEmulator(platform_channels(), RealClock())) as server:
        first = serial.serial_for_url(server.url, timeout=1.0)
        first.write(b":GN")
        time.sleep(0.05)  # let the server take the half line before the client goes
        first.close()
        second = serial.serial_for_url(server.url, timeout=1.0)
        check_pairs(second, [(b":GNC\n", b":N15\n")])
        second.close()


def test_the_driver_ends_a_half_line_left_on_a_pty_when_it_opens_the_link():
    with EmulatorServer.on_pty(McsEmulator(platform_channels(), RealClock())) as server:
        first = serial.Serial(server.url)
        first.write(b":GN")
        first.close()
        transport = Transport(server.url, read_timeout_s=0.05, deadline_s=0.3)
        assert McsController(transport).num_channels() == 15
        transport.close()


@pytest.mark.parametrize(
    ("flags", "expect"),
    [
        (["--drop", "1.0"], b""),
        (["--garble", "1.0"], "garbled"),
        (["--delay", "0.4"], "late"),
    ],
)
def test_fault_injection_from_the_command_line(flags, expect):
    proc = subprocess.Popen(
        [sys.executable, "-m", "rig.emulate", "mcs", "--tcp", "127.0.0.1:0", "--seed", "5", *flags],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        port = serial.serial_for_url(proc.stdout.readline().strip(), timeout=0.15)
        port.write(b":GNC\n")
        first = port.read_until(b"\n")
        port.timeout = 1.0
        if expect == b"":
            assert first == b"" and port.read_until(b"\n") == b""
        elif expect == "garbled":
            assert first not in (b"", b":N15\n")
        else:
            assert first == b"" and port.read_until(b"\n") == b":N15\n"
        port.close()
    finally:
        proc.terminate()
        proc.wait(timeout=5)
        assert proc.stdout is not None
        proc.stdout.close()


@pytest.mark.parametrize(
    "flags", [["--drop", "1.5"], ["--drop", "0.6", "--garble", "0.6"], ["--delay", "-1"]]
)
def test_bad_fault_flags_are_bad_usage(flags, capsys):
    from rig.emulate.__main__ import main

    with pytest.raises(SystemExit) as info:
        main(["mcs", "--pty", *flags])
    assert info.value.code == 2
    assert "--d" in capsys.readouterr().err


def test_acceleration_and_settling_lengthen_a_move_on_the_step_clock():
    spec = platform_channels()[0]
    timed = [dataclasses.replace(spec, accel=4e6, settle_s=0.05, settle=0)]
    emulator = McsEmulator(timed, StepClock(0.001))
    for line in (":FRM0,0,0,0",) + (":GS0",) * 1600 + (":SCLS0,2000000", ":MPA0,8000000,0"):
        emulator.handle(line)
    assert emulator.handle(":GS0") == ":S0,4"
    start = emulator.clock.now()
    while emulator.handle(":GS0") != ":S0,0":
        assert emulator.clock.now() - start < 5.0
    # 2 mm at 2 mm/s with 4 mm/s² ramps: 1 s + 0.5 s, then 50 ms of settling.
    assert emulator.clock.now() - start == pytest.approx(1.0 + 0.5 + 0.05, abs=0.003)
    emulator.clock.advance(0.25)
    assert emulator.clock.now() - start == pytest.approx(1.8, abs=0.003)
