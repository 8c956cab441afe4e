"""A ledger that cannot record the trial: `ogrg trial` says so in one line naming the file, exits 2 ("could not
run") and never opens the rig, so nothing moves."""

from __future__ import annotations

import os
import sqlite3
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from ogrg_robot.errors import OgrgError
from trials.ledger import BUSY_TIMEOUT_ENV, Ledger, LedgerError

OGRG = str(Path(sys.executable).with_name("ogrg"))


def run_trial(data: Path, **env: str) -> subprocess.CompletedProcess:
    environment = {**os.environ, "HF_HUB_OFFLINE": "1", "TRANSFORMERS_OFFLINE": "1", **env}
    return subprocess.run([OGRG, "trial", "-i", "pass the sponge", "--grounder", "oracle", "--grasp", "geometric",
                           "--data-dir", str(data)], capture_output=True, text=True, env=environment, timeout=120)


def assert_could_not_run(result: subprocess.CompletedProcess, data: Path, *words: str) -> str:
    (line,) = result.stderr.strip().splitlines()
    assert result.returncode == 2 and line.startswith("error: "), result.stderr
    assert "rig:" not in result.stdout and not list(data.glob("recordings/*.rrd"))  # the rig never opened
    for word in words:
        assert word in line, line
    return line


def test_a_damaged_ledger_is_one_line_and_no_trial(tmp_path):
    data = tmp_path / "data"
    data.mkdir()
    ledger = data / "ledger.sqlite"
    ledger.write_bytes(os.urandom(4096))
    line = assert_could_not_run(run_trial(data), data, str(ledger), "damaged", "mv ")
    assert "not a database" in line
    assert ledger.stat().st_size == 4096  # left as it was, for whoever looks at it


LOCKER = """
import sqlite3, sys
conn = sqlite3.connect({path!r}, isolation_level=None)
conn.execute("PRAGMA journal_mode=WAL")
conn.execute("CREATE TABLE IF NOT EXISTS held (x)")
conn.execute("BEGIN EXCLUSIVE")
print("locked", flush=True)
sys.stdin.readline()
"""


def test_a_locked_ledger_is_one_line_and_no_trial(tmp_path):
    data = tmp_path / "data"
    data.mkdir()
    ledger = data / "ledger.sqlite"
    locker = subprocess.Popen([sys.executable, "-c", textwrap.dedent(LOCKER.format(path=str(ledger)))],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert locker.stdout is not None and locker.stdout.readline().strip() == "locked"
        result = run_trial(data, **{BUSY_TIMEOUT_ENV: "0.2"})
    finally:
        locker.communicate("\n", timeout=30)
    assert_could_not_run(result, data, str(ledger), "locked by another process", "fuser")


def test_an_unwritable_ledger_is_one_line_and_no_trial(tmp_path):
    data = tmp_path / "data"
    (data / "ledger.sqlite").mkdir(parents=True)  # where the file should be, nothing can be written
    assert_could_not_run(run_trial(data), data, str(data / "ledger.sqlite"), "cannot be written", "--data-dir")


def test_a_data_directory_that_cannot_be_made_is_one_line(tmp_path):
    (tmp_path / "a-file").write_text("")
    data = tmp_path / "a-file" / "data"
    result = run_trial(data)
    (line,) = result.stderr.strip().splitlines()
    assert result.returncode == 2 and str(data) in line and "--data-dir" in line, result.stderr


def test_ledger_errors_are_ogrg_errors_and_a_duplicate_id_keeps_its_own_message(tmp_path):
    path = tmp_path / "ledger.sqlite"
    ledger = Ledger(path)
    trial_id = ledger.start(rig="sim")
    with pytest.raises(OgrgError, match="already in the ledger"):
        ledger.start(trial_id)
    path.unlink()
    path.write_bytes(b"not sqlite" * 100)
    with pytest.raises(LedgerError, match="damaged"):
        ledger.rows()
    with sqlite3.connect(tmp_path / "other.sqlite") as conn:  # a healthy file is untouched by all this
        conn.execute("CREATE TABLE t (x)")
    assert len(Ledger(tmp_path / "other.sqlite")) == 0
