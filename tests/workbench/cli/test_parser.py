"""The command table: every command listed with its help, only the running one imported."""

import argparse
import json
import subprocess
import sys
from pathlib import Path

from workbench.cli import COMMANDS, build_parser, named_command

ROOT = Path(__file__).resolve().parents[3]


def _subcommand_helps(parser: argparse.ArgumentParser) -> dict[str, str | None]:
    (action,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return {a.dest: a.help for a in action._choices_actions}


def _loaded_after(code: str) -> set[str]:
    """Modules loaded by a fresh interpreter after running ``code``."""
    probe = f"import sys\n{code}\nprint(' '.join(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True,
                         text=True, check=True)  # fmt: skip
    return set(out.stdout.split())


def test_the_table_gives_each_command_the_help_its_module_registers():
    table = {module.replace("_", "-"): text for module, text in COMMANDS.items()}
    assert _subcommand_helps(build_parser()) == table
    assert _subcommand_helps(build_parser(())) == table


def test_help_lists_every_command_without_importing_any():
    out = subprocess.run([sys.executable, "-m", "workbench", "--help"], cwd=ROOT,
                         capture_output=True, text=True, check=True).stdout  # fmt: skip
    flat = "".join(out.split())  # argparse wraps lines, also after a hyphen
    for module, text in COMMANDS.items():
        assert module.replace("_", "-") in out and "".join(text.split()) in flat
    code = (
        "from workbench.cli import main\ntry:\n    main(['--help'])\nexcept SystemExit:\n    pass"
    )
    loaded = _loaded_after(code)
    assert {m for m in loaded if m.startswith("workbench.cli.")} == set()


def test_only_the_running_command_is_imported_and_detect_starts_without_open3d():
    code = (
        "from workbench.cli import main\ntry:\n    main(['-v', 'detect', '--help'])\n"
        "except SystemExit:\n    pass\nimport workbench.detection"
    )
    loaded = _loaded_after(code)
    assert {m for m in loaded if m.startswith("workbench.cli.")} == {"workbench.cli.detect"}
    # Everything detect imports before reading its first image: Open3D waits for the first
    # grasp search, scipy.signal is not used at all.
    assert "open3d" not in loaded and "scipy.signal" not in loaded
    assert "recon.detect" in loaded


def test_detecting_and_planning_a_graspable_bond_never_imports_open3d(tmp_path):
    # A detection worker's memory: Open3D alone is about 200 MB (docs/benchmarks.md, issue 14).
    sample = ROOT / "datasets" / "sample"
    out = tmp_path / "result.json"
    code = (
        "from workbench.cli import main\n"
        f"main(['detect', '{sample}/b0003/c1.png', '{sample}/b0003/c2.png',"
        f" '--calib', '{sample}/calib.json', '--out', '{out}'])"
    )
    loaded = _loaded_after(code)
    assert '"graspable": true' in out.read_text()
    assert "grasp.conditions" in loaded and "open3d" not in loaded


def test_the_command_is_the_first_word_that_is_not_an_option():
    assert named_command(["-v", "-v", "detect", "--out", "x"]) == "detect"
    assert named_command(["--help"]) is None


def _two_bond_dataset(folder: Path) -> Path:
    """The first two bonds of the sample dataset, indexed from ``folder``."""
    sample = ROOT / "datasets" / "sample"
    bonds = [
        {"id": b, "images": {c: str(sample / b / f"{c.lower()}.png") for c in ("C1", "C2")}}
        for b in ("b0001", "b0002")
    ]
    index = {"format": "fiberbond-dataset/1", "name": "two", "calib": str(sample / "calib.json"),
             "bonds": bonds}  # fmt: skip
    folder.mkdir()
    (folder / "dataset.json").write_text(json.dumps(index))
    return folder


# What a process that decodes or computes a bond loads; a pool's parent only dispatches.
_VISION = {"numba", "scipy", "cv2", "PIL", "skimage", "open3d", "recon.analyse", "recon.detect",
           "workbench.detection"}  # fmt: skip


def test_the_parent_of_a_pool_run_imports_no_vision_stack(tmp_path):
    dataset = _two_bond_dataset(tmp_path / "two")

    def run(workers: str) -> set[str]:
        out = tmp_path / f"out{workers}"
        code = (
            "from workbench.cli import main\n"
            f"assert main(['detect', '--dataset', '{dataset}', '--out', '{out}',"
            f" '--workers', '{workers}']) == 0"
        )
        loaded = _loaded_after(code)
        assert sorted(p.name for p in out.glob("b*.json")) == ["b0001.json", "b0002.json"]
        return loaded

    # The workers (forked from the server) import it; the parent reads the configs, checks
    # what is current and hands the bonds over with no SciPy, numba or OpenCV loaded.
    assert run("2") & _VISION == set()
    # In this process the same run loads all of it: the check above can fail.
    assert run("1") >= _VISION - {"skimage", "open3d"}
    # Run again, every bond is current: nothing is computed, nor imported for it.
    assert run("1") & _VISION == set()
