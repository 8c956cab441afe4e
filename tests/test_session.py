"""Sessions: a plan's slots, and a simulated session run unattended, killed in its middle and resumed."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest

from ogrg_robot.errors import OgrgError
from ogrg_robot.session import parse_plan, slots

OGRG = str(Path(sys.executable).with_name("ogrg"))
INSTRUCTIONS = ["pass the mustard bottle below the sponge", "pass the sponge",
                "pass the mustard bottle to the upper left of the sponge"]
PLAN = f'''name = "tuesday"
[[block]]
instructions = {INSTRUCTIONS!r}
repeats = 5
scene = "demo"
'''.replace("'", '"')


def test_a_plan_takes_turns_over_its_instructions_and_refuses_bad_keys():
    plan = parse_plan(PLAN, "plan.toml")
    laid_out = slots(plan)
    assert plan.name == "tuesday" and len(laid_out) == 15
    assert [s.instruction for s in laid_out[:4]] == [*INSTRUCTIONS, INSTRUCTIONS[0]]
    assert [s.key for s in laid_out] == [str(n) for n in range(1, 16)] and laid_out[-1].repeat == 5
    with pytest.raises(OgrgError, match="block 1: unknown keys \\['repeat'\\]"):
        parse_plan('[[block]]\ninstructions = ["pass the sponge"]\nrepeat = 2\n', "p.toml")
    with pytest.raises(OgrgError, match="scene must be one of demo, random"):
        parse_plan('[[block]]\ninstructions = ["pass the sponge"]\nscene = "kitchen"\n', "p.toml")
    with pytest.raises(OgrgError, match="no \\[\\[block\\]\\]"):
        parse_plan('name = "x"\n', "p.toml")


def test_a_session_runs_its_trials_on_the_backend_it_began_with():
    from ogrg_robot.cli.session import trial_request

    slot = slots(parse_plan(PLAN, "plan.toml"))[0]
    options = {"grounder": "auto", "grasp": "auto", "inference": "shipped", "operator": "", "checkpoint": None,
               "mgn_checkpoint": None}
    older = {"rig": "sim", "options": options}  # stored before sessions had --backend
    newer = {"rig": "sim", "options": {**options, "backend": "onnx"}}
    assert trial_request(older, slot, yes=True, quiet=True, data_dir=None).inference.backend == "torch"
    request = trial_request(newer, slot, yes=True, quiet=True, data_dir=None)
    assert request.inference.backend == "onnx" and request.instruction == slot.instruction


def test_a_session_with_an_unknown_backend_is_refused_in_one_line_before_it_exists(tmp_path):
    (tmp_path / "plan.toml").write_text(PLAN)
    proc = subprocess.run([OGRG, "session", "run", str(tmp_path / "plan.toml"), "--yes", "--backend", "tflite",
                           "--data-dir", str(tmp_path / "data")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip() == "error: unknown --backend 'tflite'; choose one of torch, torch-bf16, onnx"
    assert not (tmp_path / "data" / "ledger.sqlite").exists() or not session_rows(tmp_path / "data")


def session_rows(data: Path) -> list[sqlite3.Row]:
    with sqlite3.connect(data / "ledger.sqlite") as conn:
        conn.row_factory = sqlite3.Row
        return conn.execute("SELECT * FROM trials ORDER BY started_at").fetchall()


@pytest.mark.slow
def test_a_killed_session_resumes_with_no_trial_lost_or_run_twice(tmp_path):
    plan, data = tmp_path / "plan.toml", tmp_path / "data"
    plan.write_text(PLAN)
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "TRANSFORMERS_OFFLINE": "1"}
    child = subprocess.Popen([OGRG, "session", "run", str(plan), "--rig", "sim", "--yes", "--grounder", "oracle",
                              "--grasp", "geometric", "--data-dir", str(data)],
                             stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    lines: list[str] = []
    try:
        assert child.stdout is not None
        for line in child.stdout:  # run to the middle: trial 8 has begun to move
            lines.append(line.rstrip("\n"))
            if lines[-1] == "  execute ..." and any(x.startswith("trial 8/15:") for x in lines):
                child.kill()
                break
        child.wait(timeout=60)
    finally:
        if child.poll() is None:
            child.kill()
    assert child.returncode == -signal.SIGKILL, (lines, child.stderr.read() if child.stderr else "")
    session_id = lines[0].split()[1]
    assert lines[0].startswith("session s") and any(" 7/15  ETA" in x and "grasped 7/7" in x for x in lines)

    resumed = subprocess.run([OGRG, "session", "resume", session_id, "--yes", "-q", "--data-dir", str(data)],
                             stdin=subprocess.DEVNULL, capture_output=True, text=True, env=env, timeout=600)
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    assert "trial 8/15" in resumed.stdout and "trial 7/15" not in resumed.stdout  # went on where it stopped
    assert "15/15" in resumed.stdout and f"session {session_id} finished" in resumed.stdout

    rows = [r for r in session_rows(data) if r["session_id"] == session_id]
    finished = Counter(r["session_slot"] for r in rows if r["status"] in ("done", "failed"))
    assert finished == Counter(str(n) for n in range(1, 16))  # each slot finished exactly once
    (killed,) = [r for r in rows if r["status"] == "aborted"]  # the trial the kill cut short, marked on resume
    assert killed["session_slot"] == "8" and "died" in killed["failure_reason"]
    assert {r["instruction"] for r in rows} == set(INSTRUCTIONS)

    report = subprocess.run([OGRG, "trials", "report", "--session", session_id, "--by", "session",
                             "--data-dir", str(data)], capture_output=True, text=True, env=env, timeout=120)
    assert report.returncode == 0, report.stderr
    (line,) = [x for x in report.stdout.splitlines() if x.startswith(session_id)]
    assert " 15 " in line and "(15/15)" in line and "[79.6, 100.0]" in line  # Wilson 95% of 15/15
    assert "not counted: 1 aborted" in report.stdout

    again = subprocess.run([OGRG, "session", "resume", session_id, "--yes", "--data-dir", str(data)],
                           capture_output=True, text=True, env=env, timeout=120)
    assert again.returncode == 2 and "has finished: nothing to resume" in again.stderr


def test_a_simulated_session_without_a_terminal_needs_yes(tmp_path):
    plan = tmp_path / "plan.toml"
    plan.write_text(PLAN)
    result = subprocess.run([OGRG, "session", "run", str(plan), "--data-dir", str(tmp_path / "data")],
                            stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and "--yes" in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "data" / "recordings").exists() or not list((tmp_path / "data" / "recordings").iterdir())


def read_until(fd: int, seen: list[str], text: str, count: int, timeout_s: float = 120) -> None:
    """Read the terminal until ``text`` has appeared ``count`` times in all that was read (``seen``)."""
    import select

    while "".join(seen).count(text) < count:
        ready, _, _ = select.select([fd], [], [], timeout_s)
        assert ready, f"no {text!r} (#{count}) on the terminal: {''.join(seen)[-2000:]}"
        try:
            seen.append(os.read(fd, 4096).decode(errors="replace"))
        except OSError:  # the child closed the terminal
            raise AssertionError(f"the session ended before {text!r} (#{count}): {''.join(seen)[-2000:]}") from None


@pytest.mark.slow
def test_the_operator_goes_on_redoes_skips_and_stops_at_the_prompt(tmp_path):
    import pty

    plan, data = tmp_path / "plan.toml", tmp_path / "data"
    plan.write_text('name = "prompts"\n[[block]]\ninstructions = ["pass the sponge"]\nrepeats = 3\n')
    master, slave = pty.openpty()
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "TRANSFORMERS_OFFLINE": "1"}
    child = subprocess.Popen([OGRG, "session", "run", str(plan), "--rig", "sim", "--grounder", "oracle", "--grasp",
                              "geometric", "-q", "--data-dir", str(data)],
                             stdin=slave, stdout=slave, stderr=slave, env=env, close_fds=True)
    os.close(slave)
    seen: list[str] = []
    try:
        # slot 1: go on; then r: redo slot 1; go on; then s: skip slot 2; then q at slot 3.
        for n, answer in enumerate(["", "r", "", "s", "q"], 1):
            read_until(master, seen, "reset the scene", n)
            os.write(master, (answer + "\r").encode())
        assert child.wait(timeout=120) == 1
    finally:
        if child.poll() is None:
            child.kill()
        os.close(master)
    rows = session_rows(data)
    assert [(r["session_slot"], r["status"]) for r in rows] == [("1", "aborted"), ("1", "done")]
    assert rows[0]["failure_reason"] == "redone by the operator in the session"
    with sqlite3.connect(data / "ledger.sqlite") as conn:
        (status, skipped, session_id), = conn.execute("SELECT status, skipped, id FROM sessions").fetchall()
    assert status == "stopped" and skipped == '["2"]'

    resumed = subprocess.run([OGRG, "session", "resume", session_id, "--yes", "-q", "--data-dir", str(data)],
                             stdin=subprocess.DEVNULL, capture_output=True, text=True, env=env, timeout=300)
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    assert [r["session_slot"] for r in session_rows(data)] == ["1", "1", "3"]  # only slot 3 was left
