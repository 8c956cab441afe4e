"""mypy guards the loop's services: a wrong argument type is a type error, not a surprise mid-trial."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow

HEADER = """
from ogrg_robot.grounders.oracle import OracleGrounder
from ogrg_robot.loop import Services
from ogrg_robot.motion.kinematics import ArmKinematics
from ogrg_robot.grasp.geometric import GeometricGraspPredictor
from trials.ledger import Ledger

def build(grounder: OracleGrounder, ledger: Ledger) -> Services:
"""


def _mypy(tmp_path: Path, body: str) -> subprocess.CompletedProcess:
    snippet = tmp_path / "snippet.py"
    snippet.write_text(HEADER + body)
    return subprocess.run([sys.executable, "-m", "mypy", "--config-file", str(ROOT / "pyproject.toml"),
                           "--cache-dir", str(ROOT / ".mypy_cache"), str(snippet)],
                          cwd=ROOT, capture_output=True, text=True)


def test_services_built_with_the_right_types_pass(tmp_path):
    result = _mypy(tmp_path, "    return Services(grounder=grounder, predictor=GeometricGraspPredictor(), "
                             "kinematics=ArmKinematics(), ledger=ledger)\n")
    assert result.returncode == 0, result.stdout


@pytest.mark.parametrize("wrong", [
    "kinematics=object()",  # not an ArmKinematics
    "kinematics=ArmKinematics(), ledger='trials.sqlite'",  # a path where a ledger goes
    "kinematics=ArmKinematics(), recorder_factory=lambda trial_id: None",  # a factory missing its metadata argument
])
def test_a_wrong_argument_type_to_the_loops_services_fails_mypy(tmp_path, wrong):
    result = _mypy(tmp_path, f"    return Services(grounder=grounder, predictor=None, {wrong})\n")
    assert result.returncode == 1 and "snippet.py" in result.stdout, result.stdout
