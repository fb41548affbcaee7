"""The demo session's traffic log: timestamped, directional and readable."""

from __future__ import annotations

import re

from rig.demo import record_demo

LINE = re.compile(r"^\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{6}Z (mcs|navitar)\s+(->|<-|!!) .+$")


def test_demo_traffic_log(tmp_path):
    path = record_demo(tmp_path / "session.log")
    lines = path.read_text(encoding="utf-8").splitlines()
    assert lines and all(LINE.match(line) for line in lines)
    text = "\n".join(lines)
    for expected in (
        "-> :SCM0",
        "-> :FRM0,0,0,0",
        "-> :SCLS0,4000000",
        "-> :SPL0,200000,11800000",
        "-> :MPA0,6200000,0",
        "-> :MGOA9,3000,20000",
        "-> :MAA12,17761692,0,0",
        "(write TARGET[1] = 13455)",
        "(register 0x12 = 13455)",
    ):
        assert expected in text, expected
    # The link opens with a bare LF (no reply); then every command got its reply.
    assert lines[0].endswith("mcs      -> (line terminator)")
    assert sum(" -> " in x for x in lines[1:]) == sum(" <- " in x for x in lines)
