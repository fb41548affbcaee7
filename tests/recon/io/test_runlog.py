"""Run log: append-only records, read back; a line cut off by a kill is reported, not fatal."""

from __future__ import annotations

import numpy as np
import pytest

from recon.errors import FormatError
from recon.io.runlog import RunLogWriter, read_run_log, start_record


def test_records_round_trip_and_a_complete_log_says_so(tmp_path):
    path = tmp_path / "log.jsonl"
    with RunLogWriter(path) as log:
        log.write("start", 0.0, **start_record({"bond": "b1"}, {"python": "3.11"}))
        log.write("step", 0.5, step="detect", done=True)
        log.write("grip", 1.25, gripper="N", sensor_um=np.array([1.0, 2.0, 3.0]),
                  sample_shift_um=[0.0, 0.0], sample_turn_rad=np.float64(0.3))  # fmt: skip
        log.write("end", 2.0, outcome="broken")
    run = read_run_log(path)
    assert run.complete and not run.torn_tail
    assert run.start["config"] == {"bond": "b1"}
    assert run.events("grip")[0]["sensor_um"] == [1.0, 2.0, 3.0]
    assert run.last_step == "detect"
    assert "complete, outcome 'broken'" in run.describe()
    with pytest.raises(FileExistsError):
        RunLogWriter(path)  # never rewritten


def test_each_record_is_in_the_file_as_soon_as_it_is_written(tmp_path):
    """A kill loses nothing already logged: no record waits in a buffer for the next."""
    path = tmp_path / "log.jsonl"
    with RunLogWriter(path) as log:
        log.write("start", 0.0, **start_record({}, {}))
        for i in range(3):
            log.write("step", float(i), step="detect", done=False)
            run = read_run_log(path)  # another handle, while the writer is open
            assert len(run.records) == i + 2 and not run.torn_tail
            assert run.records[-1]["t_s"] == float(i)


def test_a_killed_run_reads_as_incomplete_with_its_torn_line_left_out(tmp_path):
    path = tmp_path / "log.jsonl"
    with RunLogWriter(path, fsync=False) as log:
        log.write("start", 0.0, **start_record({}, {}))
        log.write("step", 0.5, step="approach", done=True)
        log.write("pull", 0.6, resumable=False)
    with path.open("a") as f:
        f.write('{"event": "force", "t_s": 0.9, "samp')  # the kill came mid-write
    run = read_run_log(path)
    assert not run.complete and run.torn_tail
    assert [r["event"] for r in run.records] == ["start", "step", "pull"]
    text = run.describe()
    assert "INCOMPLETE" in text and "'approach'" in text and "cannot be resumed" in text


def test_a_log_without_its_start_record_is_refused(tmp_path):
    path = tmp_path / "log.jsonl"
    path.write_text('{"event": "step", "t_s": 0}\n')
    with pytest.raises(FormatError, match="start"):
        read_run_log(path)
    path.write_text("not json\n")
    with pytest.raises(FormatError, match="line 1"):
        read_run_log(path)
