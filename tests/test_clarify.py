"""Clarification instead of refusal (#19): on a terminal `ogrg trial` asks which object where several match."""

from __future__ import annotations

import os
import pty
import re
import select
import subprocess
import sys
import time
from pathlib import Path

from ogrg_robot import language
from ogrg_robot.language import clarify
from ogrg_robot.sim import scenes

OGRG = str(Path(sys.executable).parent / "ogrg")
DEMO = scenes.spec_objects(scenes.demo_scene())  # 1: below the sponge (2), 3: lower right, 4: upper left


def on_a_terminal(args: list[str], data_dir: Path, answer: bytes | None, timeout: float = 300) -> tuple[str, int]:
    """``ogrg ARGS`` on a pseudo-terminal, typing ``answer`` at the question; its output and exit code."""
    pid, fd = pty.fork()
    if pid == 0:  # the child: the command, with the terminal as stdin and stdout
        os.environ["OGRG_DATA_DIR"] = str(data_dir)
        os.execv(OGRG, [OGRG, *args])
    out, asked, end = b"", False, time.monotonic() + timeout
    while time.monotonic() < end:
        if not select.select([fd], [], [], 1.0)[0]:
            continue
        try:
            chunk = os.read(fd, 4096)
        except OSError:  # the child closed the terminal
            break
        if not chunk:
            break
        out += chunk
        if answer is not None and not asked and re.search(rb"which one\? \(1-\d\): $", out):  # the whole prompt
            os.write(fd, answer)
            asked = True
    _, status = os.waitpid(pid, 0)
    os.close(fd)
    return out.decode(errors="replace").replace("\r\n", "\n"), os.waitstatus_to_exitcode(status)


def test_candidates_are_named_by_where_they_are():
    said = {o.instance_id: clarify.where_said(o.position) for o in DEMO}
    assert said[1] == "middle, near" and said[3] == "right, near" and said[4] == "left, far"
    assert [o.instance_id for o in clarify.matching("pass the mustard bottle", DEMO)] == [1, 3, 4]
    for target in (1, 3, 4):
        assert language.resolve(clarify.naming(DEMO, target), DEMO) == target


def test_the_prompt_asks_which_bottle_and_grasps_the_chosen_one(tmp_path):
    out, code = on_a_terminal(["trial", "--grounder", "oracle", "-i", "pass the mustard bottle"], tmp_path, b"2\n")
    assert code == 0, out
    assert "'pass the mustard bottle' matches 3 objects:" in out
    assert "2: the mustard bottle (right, near)" in out
    (clarified,) = [line.split("clarified: ")[1] for line in out.splitlines() if "clarified: " in line]
    assert language.resolve(clarified, DEMO) == 3  # the bottle to the sponge's lower right, as chosen
    assert "right object; grasped" in out


def test_no_input_keeps_the_one_line_refusal_on_a_terminal(tmp_path):
    out, code = on_a_terminal(["trial", "--grounder", "oracle", "--no-input", "-i", "pass the mustard bottle"],
                              tmp_path, None)
    assert code != 0 and "which one?" not in out
    assert "3 objects match 'the mustard bottle'" in out and "Traceback" not in out


def test_without_a_terminal_the_ambiguous_instruction_is_refused_in_one_line(tmp_path):
    proc = subprocess.run([OGRG, "trial", "--grounder", "oracle", "-i", "pass the mustard bottle"], check=False,
                          stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=300,
                          env={**os.environ, "OGRG_DATA_DIR": str(tmp_path)})
    assert proc.returncode != 0 and "which one?" not in proc.stdout
    assert "3 objects match 'the mustard bottle'" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
