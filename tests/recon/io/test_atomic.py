"""Atomic replacement keeps the old file when writing fails half-way."""

import pytest

from recon.io.atomic import replace_atomically, write_bytes_atomically


def test_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    path = write_bytes_atomically(tmp_path / "out.ply", b"old")

    def half_then_fail(tmp):
        tmp.write_bytes(b"ne")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        replace_atomically(path, half_then_fail)
    assert path.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.ply"]
    write_bytes_atomically(path, b"new")
    assert path.read_bytes() == b"new"
