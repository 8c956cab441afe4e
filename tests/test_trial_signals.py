"""`ogrg trial` in its own process on the simulated rig, stopped mid-motion by SIGTERM, SIGHUP or SIGKILL.

Each test waits for the live output's "execute ..." line (the motion has begun), never on a clock. The rig is
the simulated one at 1% of the arm's limits, so the motion lasts seconds and the signal lands inside it.
"""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from ogrg_robot import record as R
from ogrg_robot.sim.scenes import DEMO_INSTRUCTION
from ogrg_robot.signals import STOP_SIGNALS

OGRG = str(Path(sys.executable).with_name("ogrg"))
RERUN = str(Path(sys.executable).with_name("rerun"))
SLOW_RIG = 'name = "slow-sim"\ndriver = "sim"\n[safety]\nspeed_scale = 0.01\n'
EXECUTE_STARTS = "  execute ..."

pytestmark = pytest.mark.slow


def start_trial(tmp_path: Path) -> subprocess.Popen:
    """`ogrg trial` on the slow simulated rig, its output piped (the live lines come one per line)."""
    rig = tmp_path / "slow-sim.toml"
    rig.write_text(SLOW_RIG)
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "TRANSFORMERS_OFFLINE": "1"}
    return subprocess.Popen([OGRG, "trial", "--rig", str(rig), "-i", DEMO_INSTRUCTION, "--grounder", "oracle",
                             "--grasp", "geometric", "--data-dir", str(tmp_path / "data")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)


def wait_for_line(child: subprocess.Popen, wanted: str) -> list[str]:
    """The lines printed up to and including ``wanted``; fails with stderr if the process ends first."""
    assert child.stdout is not None and child.stderr is not None
    lines = []
    for line in child.stdout:
        lines.append(line.rstrip("\n"))
        if lines[-1] == wanted:
            return lines
    raise AssertionError(f"no {wanted!r} line; stdout {lines}, stderr {child.stderr.read()}")


def only_row(data: Path) -> sqlite3.Row:
    """The ledger's one row as SQLite holds it (not through Ledger, which would reap dead processes' rows)."""
    with sqlite3.connect(data / "ledger.sqlite") as conn:
        conn.row_factory = sqlite3.Row
        (row,) = conn.execute("SELECT * FROM trials").fetchall()
    return row


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP], ids=["SIGTERM", "SIGHUP"])
def test_a_stop_signal_mid_motion_aborts_the_trial_like_ctrl_c(tmp_path, signum):
    from ogrg_robot.replay import RecordingFile, summarize

    child = start_trial(tmp_path)
    try:
        lines = wait_for_line(child, EXECUTE_STARTS)
        assert "  plan ..." in lines and any(line.startswith("  ground ") and "mustard_bottle" in line for line in lines)
        assert only_row(tmp_path / "data")["status"] == "running"
        child.send_signal(signum)
        out, err = child.communicate(timeout=120)
    finally:
        if child.poll() is None:
            child.kill()
    assert child.returncode == 128 + signum, err
    reason = STOP_SIGNALS[signum]
    assert f"aborted ({reason}): the arm was stopped" in err and "Traceback" not in err

    row = only_row(tmp_path / "data")  # marked by the process itself: nobody has reopened the ledger
    assert row["status"] == "aborted" and row["failure_reason"] == reason and row["finished_at"]

    recording = Path(row["recording_path"])
    verified = subprocess.run([RERUN, "rrd", "verify", str(recording)], capture_output=True, text=True, timeout=60)
    assert verified.returncode == 0, verified.stdout + verified.stderr
    opened = RecordingFile(recording)
    assert opened.complete and opened.recording_id == row["id"]
    summary = summarize(recording)
    assert summary.verdict["status"] == "aborted" and summary.verdict["failure_reason"] == reason
    assert "execute" in summary.phases and opened.has(R.joint_entity(R.MEASURED_JOINTS, 0))
    # The gripper stays as it is: no open or close is commanded once the trial is aborted.
    (abort_time,) = [t for t, v in opened.column(R.EVENTS, "TextLog:text") if v.as_py()[0] == f"aborted: {reason}"]
    commands = opened.column(R.GRIPPER_COMMAND, "TextLog:text")
    assert all(t is not None and t < abort_time for t, _ in commands), commands


def test_after_sigkill_the_recording_reads_back_up_to_its_last_phase(tmp_path):
    from ogrg_robot.replay import RecordingFile
    from trials.ledger import Ledger

    child = start_trial(tmp_path)
    try:
        wait_for_line(child, EXECUTE_STARTS)  # perceive, ground, grasp and plan have ended
        child.kill()
        child.wait(timeout=60)
    finally:
        if child.poll() is None:
            child.kill()
    assert child.returncode == -signal.SIGKILL

    row = only_row(tmp_path / "data")
    assert row["status"] == "running"  # nobody could mark it; the next opening of the ledger does
    opened = RecordingFile(row["recording_path"])
    assert not opened.complete and opened.recording_id == row["id"]
    for entity in (R.INSTRUCTION, R.RGB, R.DEPTH, R.TARGET_MASK, R.GRASP_POSE, R.joint_entity(R.PLANNED_JOINTS, 0)):
        assert opened.has(entity), entity
    for phase in ("perceive", "ground", "grasp", "plan"):
        assert opened.has(f"{R.PHASE_DURATIONS}/{phase}"), phase
    assert Ledger(tmp_path / "data" / "ledger.sqlite").get(row["id"])["status"] == "aborted"
