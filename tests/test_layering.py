"""The dependency direction: recon knows no grasp or rig, grasp no rig, rig no vision package.

No package or script imports the tests.
"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FORBIDDEN = {
    "recon": {"grasp", "rig", "workbench", "tests"},
    "grasp": {"rig", "workbench", "tests"},
    "rig": {"recon", "grasp", "workbench", "open3d", "skimage", "pycolmap", "pyvista", "tests"},
    "workbench": {"tests"},
    "scripts": {"tests"},
}


def _imported_packages(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_package_imports_respect_the_dependency_direction(package):
    offenders = {
        str(path.relative_to(ROOT)): sorted(_imported_packages(path) & FORBIDDEN[package])
        for path in sorted((ROOT / package).rglob("*.py"))
    }
    assert {k: v for k, v in offenders.items() if v} == {}
    assert offenders, f"no modules found under {package}/"
