"""sweep.json: round trip with relative paths, and named errors."""

import json

import numpy as np
import pytest

from recon.errors import FormatError
from recon.io.sweep import Sweep, read_sweep, write_sweep


@pytest.fixture()
def sweep_dir(tmp_path):
    (tmp_path / "calib.json").write_text("{}")
    bond = tmp_path / "b0001"
    (bond / "sweep").mkdir(parents=True)
    for cam in ("c1", "c2"):
        for k in range(3):
            (bond / "sweep" / f"{cam}_{k:02d}.png").write_bytes(b"png")
    return bond


def test_round_trip_relative_paths(sweep_dir):
    sweep = Sweep(
        calib=sweep_dir.parent / "calib.json",
        angles_rad=np.array([0.0, 0.5236, 1.0472]),
        images={
            cam: tuple(sweep_dir / "sweep" / f"{cam.lower()}_{k:02d}.png" for k in range(3))
            for cam in ("C1", "C2")
        },
    )
    path = write_sweep(sweep_dir / "sweep.json", sweep)
    doc = json.loads(path.read_text())
    assert doc["calib"] == "../calib.json"
    assert doc["images"]["C2"][2] == "sweep/c2_02.png"
    back = read_sweep(path)
    np.testing.assert_allclose(back.angles_rad, sweep.angles_rad)
    assert back.images["C1"][1].resolve() == sweep.images["C1"][1].resolve()


@pytest.mark.parametrize(
    ("edit", "key"),
    [
        (lambda d: d["images"]["C1"].pop(), "images.C1"),
        (lambda d: d["images"]["C2"].__setitem__(0, "sweep/missing.png"), "images.C2[0]"),
        (lambda d: d.pop("angles_rad"), "angles_rad"),
        (lambda d: d.__setitem__("calib", "../nope.json"), "calib"),
    ],
)
def test_bad_sweep_names_key(sweep_dir, edit, key):
    doc = {
        "format": "fiberbond-sweep/1",
        "calib": "../calib.json",
        "angles_rad": [0.0, 0.5, 1.0],
        "images": {c: [f"sweep/{c.lower()}_{k:02d}.png" for k in range(3)] for c in ("C1", "C2")},
    }
    edit(doc)
    path = sweep_dir / "sweep.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(FormatError, match=rf"sweep.json: key '{key}'".replace("[", r"\[")):
        read_sweep(path)
