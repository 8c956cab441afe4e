"""The house rules of the layout: every module imports, and the core's dependencies point down.

The core (``ogrg_robot``) may use ``calibration`` and ``trials`` only from its command layer,
which builds what the core needs (a calibrated camera pose, a ledger) and hands it down.
"""

from __future__ import annotations

import ast
import difflib
import importlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("ogrg_robot", "drivers", "calibration", "trials")
COMMAND_LAYER = (ROOT / "ogrg_robot" / "cli",)
UPPER = ("calibration", "trials", "drivers")


def _modules() -> list[str]:
    names = []
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            names.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return names


def _imported(path: Path) -> set[str]:
    """Top-level package names a source file imports, at any depth of the file (lazy imports too)."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


@pytest.mark.parametrize("module", _modules())
def test_every_module_imports(module):
    importlib.import_module(module)


def test_the_core_does_not_reach_up_into_calibration_trials_or_drivers():
    offenders = []
    for path in sorted((ROOT / "ogrg_robot").rglob("*.py")):
        if any(path.is_relative_to(layer) for layer in COMMAND_LAYER):
            continue
        wrong = sorted(_imported(path) & set(UPPER))
        if wrong:
            offenders.append(f"{path.relative_to(ROOT)} imports {', '.join(wrong)}")
    assert not offenders, "\n".join(offenders)


def test_drivers_calibration_and_trials_never_import_the_command_layer():
    offenders = []
    for package in ("drivers", "calibration", "trials"):
        for path in sorted((ROOT / package).rglob("*.py")):
            tree = ast.parse(path.read_text())
            for node in ast.walk(tree):
                if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("ogrg_robot.cli"):
                    offenders.append(str(path.relative_to(ROOT)))
    assert not offenders


def test_no_two_modules_in_a_package_differ_by_one_letter():
    close = []
    for package in PACKAGES:
        for folder in [ROOT / package, *[p for p in (ROOT / package).rglob("*") if p.is_dir()]]:
            stems = sorted(p.stem for p in folder.glob("*.py"))
            for i, a in enumerate(stems):
                for b in stems[i + 1:]:
                    if len(a) > 3 and difflib.SequenceMatcher(None, a, b).ratio() > 0.9:
                        close.append(f"{folder.relative_to(ROOT)}: {a} / {b}")
    assert not close, close
