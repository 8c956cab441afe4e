"""The trial ledger: rows written before motion, completed after, never lost or left dangling."""

from __future__ import annotations

import multiprocessing
import signal
import sqlite3
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from ogrg_robot.errors import OgrgError
from trials.ledger import Ledger, new_trial_id

RERUN = str(Path(sys.executable).with_name("rerun"))
ROWS_PER_WRITER = 50


def test_a_trial_row_goes_from_running_to_done_with_its_outcome(tmp_path):
    ledger = Ledger(tmp_path / "ledger.sqlite")
    trial_id = ledger.start(rig="sim", operator="ana", method="ogrg", checkpoint_hash="f00d",
                            instruction="pick the red box", instruction_kind="attribute", scene_id="s7")
    row = ledger.get(trial_id)
    assert row["status"] == "running" and row["finished_at"] is None
    assert row["pid"] > 0 and row["host"] and row["started_at"]
    ledger.finish(trial_id, predicted_target="red_box", target_name="red_box", grounding_correct=True,
                  grasp_success=False, failure_reason="slipped", phase_durations={"ground": 0.2, "execute": 3.5},
                  recording_path=tmp_path / "r.rrd")
    row = ledger.get(trial_id)
    assert row["status"] == "done" and row["finished_at"] >= row["started_at"]
    assert row["grounding_correct"] is True and row["grasp_success"] is False
    assert row["phase_durations"] == {"ground": 0.2, "execute": 3.5}
    assert row["recording_path"] == str(tmp_path / "r.rrd")
    assert not ledger.abort(trial_id, "too late")  # a finished trial stays finished
    assert ledger.get(trial_id)["status"] == "done"


def test_a_trial_that_could_not_move_is_failed_not_done(tmp_path):
    ledger = Ledger(tmp_path / "ledger.sqlite")
    trial_id = ledger.start(rig="sim", method="ogrg", instruction="pick the red box")
    ledger.finish(trial_id, status="failed", grounding_correct=True, failure_reason="no safe plan: unreachable")
    row = ledger.get(trial_id)
    assert row["status"] == "failed" and row["finished_at"] and row["failure_reason"].startswith("no safe plan")
    assert [r["id"] for r in ledger.rows(status="failed")] == [trial_id] and ledger.rows(status="done") == []
    assert not ledger.abort(trial_id, "too late")  # failed is finished: it stays failed
    with pytest.raises(ValueError, match="status must be one of"):
        ledger.finish(ledger.start(rig="sim"), status="crashed")


def test_the_journal_is_wal(tmp_path):
    Ledger(tmp_path / "ledger.sqlite")
    with sqlite3.connect(tmp_path / "ledger.sqlite") as conn:
        assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"


def test_labels_set_and_correct_outcomes_and_unknown_ids_fail_in_one_line(tmp_path):
    ledger = Ledger(tmp_path / "ledger.sqlite")
    trial_id = ledger.start(rig="lab-panda", method="ogrg")
    ledger.finish(trial_id)
    assert ledger.get(trial_id)["grasp_success"] is None
    ledger.label(trial_id, grounded=True, grasped=None)
    row = ledger.label(trial_id[:20], grounded=None, grasped=True)  # a unique prefix is enough
    assert (row["grounding_correct"], row["grasp_success"]) == (True, True)
    row = ledger.label(trial_id, grounded=False, grasped=None)
    assert (row["grounding_correct"], row["grasp_success"], row["label_source"]) == (False, True, "label")
    with pytest.raises(OgrgError) as error:
        ledger.label("no-such-trial", grounded=True, grasped=True)
    assert "no-such-trial" in str(error.value) and "\n" not in str(error.value)
    with pytest.raises(ValueError, match="unknown ledger fields"):
        ledger.finish(trial_id, grasp_sucess=True)  # a typo is not silently dropped


def test_rows_filter_and_order(tmp_path):
    ledger = Ledger(tmp_path / "ledger.sqlite")
    ids = [ledger.start(method=m, rig="sim") for m in ("a", "b", "a")]
    ledger.finish(ids[0])
    assert [r["id"] for r in ledger.rows(method="a")] == [ids[0], ids[2]]
    assert [r["id"] for r in ledger.rows(method="a", status="running")] == [ids[2]]
    assert [r["id"] for r in ledger.rows(newest_first=True, limit=2)] == [ids[2], ids[1]]
    assert [r["id"] for r in ledger.rows(method=["a", "b"], status="running")] == [ids[1], ids[2]]
    assert len(ledger) == 3


def test_trial_ids_are_unique_and_sortable_by_time():
    ids = [new_trial_id() for _ in range(200)]
    assert len(set(ids)) == 200
    assert [i.split("-")[0] for i in ids] == sorted(i.split("-")[0] for i in ids)


def _writer(path: str, tag: str, n: int, start_together) -> None:
    ledger = Ledger(path)
    start_together.wait(timeout=60)  # both processes write at the same time, not one after the other
    for i in range(n):
        trial_id = ledger.start(rig=tag, method="m", instruction=f"{tag}-{i}")
        ledger.finish(trial_id, grasp_success=i % 2 == 0, phase_durations={"i": i})


def test_two_processes_writing_at_once_lose_nothing(tmp_path):
    path = str(tmp_path / "ledger.sqlite")
    Ledger(path)
    ctx = multiprocessing.get_context("spawn")  # no fork of a process that may hold rerun's threads
    barrier = ctx.Barrier(2)
    writers = [ctx.Process(target=_writer, args=(path, tag, ROWS_PER_WRITER, barrier)) for tag in ("left", "right")]
    for w in writers:
        w.start()
    for w in writers:
        w.join(timeout=120)
    assert [w.exitcode for w in writers] == [0, 0]
    rows = Ledger(path).rows()
    assert len(rows) == 2 * ROWS_PER_WRITER
    for tag in ("left", "right"):
        mine = [r for r in rows if r["rig"] == tag]
        assert sorted(r["instruction"] for r in mine) == sorted(f"{tag}-{i}" for i in range(ROWS_PER_WRITER))
        assert all(r["status"] == "done" for r in mine)
        assert sum(r["grasp_success"] for r in mine) == ROWS_PER_WRITER // 2


def test_a_row_left_running_by_a_dead_process_is_marked_aborted(tmp_path):
    path = tmp_path / "ledger.sqlite"
    code = f"from trials.ledger import Ledger; import os; print(Ledger({str(path)!r}).start(rig='sim')); os._exit(9)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    dead_id = out.stdout.strip()
    live = Ledger(path, reap=False)
    assert live.get(dead_id)["status"] == "running"
    mine = live.start(rig="sim")  # this process lives: its row stays running
    with sqlite3.connect(path) as conn:  # a row from another host cannot be checked: left alone
        conn.execute("INSERT INTO trials (id, started_at, status, host, pid) VALUES ('remote', 'x', 'running', 'elsewhere', 1)")
    reopened = Ledger(path)
    dead = reopened.get(dead_id)
    assert dead["status"] == "aborted" and "died" in dead["failure_reason"] and dead["finished_at"]
    assert reopened.get(mine)["status"] == "running"
    assert reopened.get("remote")["status"] == "running"


CHILD = """
import signal
from pathlib import Path

from ogrg_robot.grasp.geometric import GeometricGraspPredictor
from ogrg_robot.grounders.oracle import OracleGrounder
from ogrg_robot.loop import Services, run_trial
from ogrg_robot.motion.kinematics import ArmKinematics
from ogrg_robot.record import TrialRecorder
from ogrg_robot.rig import sim_config
from ogrg_robot.sim import scenes
from ogrg_robot.sim.rig import open_sim_rig
from trials.ledger import Ledger

# A background job of a non-interactive shell starts with SIGINT ignored; a terminal's Ctrl-C
# arrives as Python's default handler, which this restores.
signal.signal(signal.SIGINT, signal.default_int_handler)
out = Path({out!r})


class AnnouncingArm:
    # The simulated arm; on 'descend' it says so and, once the motion is done, waits for the signal,
    # so that the signal lands inside the trial's execute step however late it comes.
    def __init__(self, arm):
        self._arm = arm

    def __getattr__(self, name):
        return getattr(self._arm, name)

    def follow(self, trajectory):
        if trajectory.label != "descend":
            return self._arm.follow(trajectory)
        print("moving", flush=True)
        result = self._arm.follow(trajectory)
        signal.pause()
        return result


rig = open_sim_rig(sim_config(), scene=scenes.demo_scene())
rig.arm = AnnouncingArm(rig.arm)
services = Services(grounder=OracleGrounder(rig.truth), predictor=GeometricGraspPredictor(),
                    kinematics=ArmKinematics(), ledger=Ledger(out / "ledger.sqlite"),
                    recorder_factory=lambda trial_id, meta: TrialRecorder(out / (trial_id + ".rrd"), trial_id, meta))
run_trial(rig, services, scenes.DEMO_INSTRUCTION)
"""


def _rows(path: Path) -> list[sqlite3.Row]:
    """The ledger's rows as SQLite holds them (not through Ledger)."""
    with sqlite3.connect(path) as conn:
        conn.row_factory = sqlite3.Row
        return conn.execute("SELECT * FROM trials").fetchall()


@pytest.mark.slow
def test_sigint_in_the_middle_of_a_motion_leaves_an_aborted_row_and_a_valid_recording(tmp_path):
    """A real trial in its own process gets a real SIGINT during 'descend' (an operator's Ctrl-C)."""
    from ogrg_robot import record as R
    from ogrg_robot.replay import RecordingFile, summarize

    script = tmp_path / "trial.py"
    script.write_text(textwrap.dedent(CHILD.format(out=str(tmp_path))))
    child = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == "moving", child.stderr.read()
        (row,) = _rows(tmp_path / "ledger.sqlite")
        assert row["status"] == "running" and row["finished_at"] is None  # the row exists before it ends
        child.send_signal(signal.SIGINT)  # mid-motion
        assert child.wait(timeout=120) == -signal.SIGINT, child.stderr.read()  # KeyboardInterrupt re-raised
    finally:
        if child.poll() is None:
            child.kill()

    (row,) = _rows(tmp_path / "ledger.sqlite")
    reason = "interrupted by the operator (Ctrl-C)"
    assert row["status"] == "aborted" and row["failure_reason"] == reason and row["finished_at"]
    assert row["instruction"] == "pass the mustard bottle below the sponge"
    recording = Path(row["recording_path"])
    result = subprocess.run([RERUN, "rrd", "verify", str(recording)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stdout + result.stderr
    opened = RecordingFile(recording)
    assert opened.complete and opened.recording_id == row["id"]
    assert opened.has(R.RGB) and opened.has(R.INSTRUCTION) and opened.has(R.joint_entity(R.MEASURED_JOINTS, 0))
    events = [v.as_py()[0] for _, v in opened.column(R.EVENTS, "TextLog:text")]
    assert f"aborted: {reason}" in events
    summary = summarize(recording)
    assert summary.verdict["status"] == "aborted" and summary.verdict["failure_reason"] == reason
    assert {"perceive", "ground", "grasp", "plan", "execute"} <= set(summary.phases)
