"""``python -m workbench synth`` end to end: files per FORMATS.md, reproducible bytes, errors."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from recon.io.calib import read_calib
from recon.io.dataset import read_dataset
from recon.io.images import read_image
from recon.io.truth import read_truth
from workbench.cli import main
from workbench.synth.bond import DEFAULT_MIX
from workbench.synth.dataset import bond_generators, choose_case, parse_cases, synth_rig

SCALE = 0.25


def _files(folder: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()
    }


def test_cli_writes_a_readable_dataset(tmp_path, capsys):
    out = tmp_path / "set"
    code = main(
        [
            "synth",
            str(out),
            "--n",
            "3",
            "--seed",
            "5",
            "--scale",
            str(SCALE),
            "--cases",
            "legal,separate",
            "triple",
        ]
    )
    assert code == 0
    assert str(out / "dataset.json") in capsys.readouterr().out
    dataset = read_dataset(out / "dataset.json")
    assert dataset.name == "set"
    assert [b.id for b in dataset.bonds] == ["b0001", "b0002", "b0003"]
    calib = read_calib(dataset.calib)
    rig = synth_rig(5, scale=SCALE)
    np.testing.assert_allclose(calib.P["C2"]["W"], rig.P("C2", "W"))
    assert calib.image_size == rig.image_size == (613, 514)
    cases = []
    for entry in dataset.bonds:
        assert entry.truth is not None
        truth = read_truth(entry.truth)
        cases.append(truth.case)
        for camera in ("C1", "C2"):
            image = read_image(entry.images[camera], size=calib.image_size)
            assert image.max() > 100
    assert cases == ["legal", "separate", "triple"]
    assert (out / "synth.json").is_file()


def test_same_seed_same_bytes_and_bond_k_independent_of_n(tmp_path):
    main(["synth", str(tmp_path / "a" / "set"), "--n", "2", "--seed", "8", "--scale", str(SCALE)])
    main(["synth", str(tmp_path / "b" / "set"), "--n", "2", "--seed", "8", "--scale", str(SCALE)])
    main(["synth", str(tmp_path / "c" / "set"), "--n", "3", "--seed", "8", "--scale", str(SCALE)])
    main(["synth", str(tmp_path / "d" / "set"), "--n", "2", "--seed", "9", "--scale", str(SCALE)])
    a, b, c, d = (_files(tmp_path / x / "set") for x in "abcd")
    assert a == b
    for name in ("calib.json", "b0001/c1.png", "b0002/c2.png", "b0002/truth.json"):
        assert c[name] == a[name]
    assert "b0003/c1.png" in c
    for name in ("calib.json", "b0001/c1.png", "b0002/truth.json"):
        assert d[name] != a[name]


def test_module_entry_point(tmp_path):
    out = tmp_path / "m"
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "workbench",
            "synth",
            str(out),
            "--n",
            "1",
            "--scale",
            "0.2",
            "--cases",
            "t-junction",
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert run.returncode == 0, run.stderr
    assert read_truth(out / "b0001" / "truth.json").case == "t-junction"


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--cases", "legal,cross"], "unknown case(s) cross"),
        (["--n", "0"], "--n must be at least 1"),
        (["--scale", "0"], "--scale must be between"),
    ],
)
def test_bad_arguments_fail_with_a_message(tmp_path, capsys, argv, message):
    assert main(["synth", str(tmp_path / "x"), *argv]) == 1
    assert message in capsys.readouterr().err
    assert not (tmp_path / "x" / "dataset.json").exists()


def test_config_file_overrides_and_refuses_misspelt_keys(tmp_path, capsys):
    good = tmp_path / "good.toml"
    good.write_text("[synth]\nlength_max_um = 1200.0\n")
    assert (
        main(["synth", str(tmp_path / "g"), "--n", "1", "--scale", "0.2", "--config", str(good)])
        == 0
    )
    truth = read_truth(tmp_path / "g" / "b0001" / "truth.json")
    for fiber in truth.fibers.values():
        length = np.linalg.norm(np.diff(fiber.centerline_um, axis=0), axis=1).sum()
        assert length <= 1200.0 * 1.01
    bad = tmp_path / "bad.toml"
    bad.write_text("[synth]\nlenght_max_um = 1200.0\n")
    assert main(["synth", str(tmp_path / "h"), "--config", str(bad)]) == 1
    assert "lenght_max_um" in capsys.readouterr().err
    inverted = tmp_path / "inverted.toml"
    inverted.write_text("[synth]\nlength_min_um = 3000.0\nlength_max_um = 2000.0\n")
    assert main(["synth", str(tmp_path / "i"), "--config", str(inverted)]) == 1
    assert "length_min_um <= length_max_um" in capsys.readouterr().err


def test_default_mix_and_cycled_cases():
    drawn = [choose_case(bond_generators(0, k)[0], k, None) for k in range(600)]
    for case, share in DEFAULT_MIX.items():
        assert abs(drawn.count(case) / 600 - share) < 0.05
    assert parse_cases(["legal, triple", "border"]) == ("legal", "triple", "border")
    picked = [choose_case(np.random.default_rng(0), k, ("legal", "border")) for k in range(4)]
    assert picked == ["legal", "border", "legal", "border"]
    assert parse_cases(None) is None
