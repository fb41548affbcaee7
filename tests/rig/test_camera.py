"""File-sequence camera: frames replayed in order from real PNG files."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from rig.camera import CameraError, FileSequenceCamera


def _frames(tmp_path, n: int = 3):
    paths = []
    for i in range(n):
        path = tmp_path / f"f{i}.png"
        cv2.imwrite(str(path), np.full((4, 6), 10 * (i + 1), np.uint8))
        paths.append(path)
    return paths


def test_grabs_in_order_then_refuses(tmp_path):
    camera = FileSequenceCamera(_frames(tmp_path), exposure_ms=100.0)
    assert [int(camera.grab()[0, 0]) for _ in range(3)] == [10, 20, 30]
    assert camera.exposure_ms == 100.0 and camera.index == 3
    with pytest.raises(CameraError, match="exhausted"):
        camera.grab()


def test_loops(tmp_path):
    camera = FileSequenceCamera(_frames(tmp_path, 2), loop=True)
    assert [int(camera.grab()[0, 0]) for _ in range(3)] == [10, 20, 10]


def test_bad_files(tmp_path):
    colour = tmp_path / "colour.png"
    cv2.imwrite(str(colour), np.zeros((4, 6, 3), np.uint8))
    with pytest.raises(CameraError, match="greyscale"):
        FileSequenceCamera([colour]).grab()
    with pytest.raises(CameraError, match="missing"):
        FileSequenceCamera([tmp_path / "none.png"]).grab()
    with pytest.raises(CameraError):
        FileSequenceCamera([])
