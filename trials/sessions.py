"""Sessions in the ledger: one row per session (its plan, rig and options, so that it can be resumed), and
the trials it ran, tagged with its id and their slot of the plan.

A slot is done when it has a finished trial (done or failed) or was skipped; a trial the operator redid is
marked aborted ("redone") and so no longer counts. Resuming runs the slots that are not done, so after a crash
no slot is lost and none is finished twice.
"""

from __future__ import annotations

import json
import os
from typing import Any

from ogrg_robot.errors import OgrgError
from trials.ledger import FINISHED, Ledger, _proc_start, new_trial_id, pid_alive, utc_now
from trials.report import Rate

SESSION_COLUMNS = {
    "id": "TEXT PRIMARY KEY",
    "name": "TEXT",
    "plan": "TEXT NOT NULL",  # the plan file's text, as it was when the session began
    "plan_path": "TEXT",
    "rig": "TEXT NOT NULL",
    "options": "TEXT",  # JSON: the trial options (grounder, grasp, checkpoints, operator, ...)
    "started_at": "TEXT NOT NULL",
    "finished_at": "TEXT",
    "status": "TEXT NOT NULL",  # running, stopped (q, Ctrl-C, a fault), finished
    "skipped": "TEXT",  # JSON list of slot keys the operator skipped
    "pid": "INTEGER",
    "host": "TEXT",
    "proc_start": "TEXT",
}
REDONE = "redone by the operator in the session"


class SessionLedger(Ledger):
    """The ledger, with every trial it starts tagged with the session and the current ``slot``."""

    def __init__(self, ledger: Ledger, session_id: str) -> None:
        super().__init__(ledger.path, reap=False, busy_timeout_s=ledger.busy_timeout_s)
        self.session_id = session_id
        self.slot: str | None = None
        self.last_trial_id: str | None = None

    def start(self, trial_id: str | None = None, **fields: Any) -> str:
        fields.setdefault("session_id", self.session_id)
        fields.setdefault("session_slot", self.slot)
        self.last_trial_id = super().start(trial_id, **fields)
        return self.last_trial_id


class SessionBook:
    """The ``sessions`` table of a ledger file."""

    def __init__(self, ledger: Ledger) -> None:
        self.ledger = ledger
        with ledger._write() as conn:
            columns = ", ".join(f"{name} {kind}" for name, kind in SESSION_COLUMNS.items())
            conn.execute(f"CREATE TABLE IF NOT EXISTS sessions ({columns})")

    def create(self, name: str, plan: str, plan_path: str, rig: str, options: dict) -> str:
        session_id = "s" + new_trial_id()
        pid = os.getpid()
        with self.ledger._write() as conn:
            conn.execute("INSERT INTO sessions (id, name, plan, plan_path, rig, options, started_at, status, "
                         "skipped, pid, host, proc_start) VALUES (?, ?, ?, ?, ?, ?, ?, 'running', '[]', ?, ?, ?)",
                         (session_id, name, plan, plan_path, rig, json.dumps(options, sort_keys=True), utc_now(),
                          pid, self.ledger.host, _proc_start(pid)))
        return session_id

    def get(self, session_id: str) -> dict:
        with self.ledger._connect() as conn:
            row = conn.execute("SELECT * FROM sessions WHERE id = ?", (session_id,)).fetchone()
            if row is None:
                row = self._by_prefix(conn, session_id)
        out = dict(row)
        out["options"] = json.loads(out["options"] or "{}")
        out["skipped"] = json.loads(out["skipped"] or "[]")
        return out

    def _by_prefix(self, conn: Any, session_id: str) -> Any:
        rows = conn.execute("SELECT * FROM sessions WHERE id LIKE ? LIMIT 2", (session_id + "%",)).fetchall()
        if len(rows) == 1:
            return rows[0]
        if rows:
            raise OgrgError(f"session id prefix {session_id!r} is ambiguous: give more characters")
        raise OgrgError(f"no session {session_id!r} in the ledger {self.ledger.path}: "
                        f"`ogrg session list` shows the ids")

    def all(self) -> list[dict]:
        with self.ledger._connect() as conn:
            return [dict(r) for r in conn.execute("SELECT * FROM sessions ORDER BY started_at DESC")]

    def claim(self, session_id: str) -> dict:
        """Take a stopped (or crashed) session over for this process; refuses one that runs or has finished."""
        session = self.get(session_id)
        if session["status"] == "finished":
            raise OgrgError(f"session {session['id']} has finished: nothing to resume "
                            f"(its report: ogrg trials report --session {session['id']})")
        if (session["status"] == "running" and session["host"] == self.ledger.host and session["pid"] is not None
                and session["pid"] != os.getpid() and pid_alive(int(session["pid"]), session["proc_start"])):
            raise OgrgError(f"session {session['id']} is running in process {session['pid']}: stop it first")
        pid = os.getpid()
        self._set(session["id"], status="running", finished_at=None, pid=pid, host=self.ledger.host,
                  proc_start=_proc_start(pid))
        return self.get(session["id"])

    def _set(self, session_id: str, **fields: Any) -> None:
        sets = ", ".join(f"{k} = ?" for k in fields)
        with self.ledger._write() as conn:
            conn.execute(f"UPDATE sessions SET {sets} WHERE id = ?", [*fields.values(), session_id])

    def stop(self, session_id: str) -> None:
        self._set(session_id, status="stopped")

    def finish(self, session_id: str) -> None:
        self._set(session_id, status="finished", finished_at=utc_now())

    def skip(self, session_id: str, slot: str) -> None:
        skipped = self.get(session_id)["skipped"]
        self._set(session_id, skipped=json.dumps(sorted({*skipped, slot}, key=int)))

    def trials(self, session_id: str) -> list[dict]:
        return self.ledger.rows(session_id=session_id)

    def done_slots(self, session_id: str) -> set[str]:
        """Slots with a finished trial, and the skipped ones."""
        finished = {r["session_slot"] for r in self.trials(session_id) if r["status"] in FINISHED}
        return finished | set(self.get(session_id)["skipped"])

    def redo(self, trial_id: str) -> None:
        """The operator wants a trial again (the scene was wrong): it stops counting."""
        self.ledger.update(trial_id, status="aborted", failure_reason=REDONE)


def grasp_rate(rows: list[dict]) -> Rate:
    """Grasp success over the session's finished, labelled trials."""
    labelled = [bool(r["grasp_success"]) for r in rows if r["status"] in FINISHED and r["grasp_success"] is not None]
    return Rate(sum(labelled), len(labelled))


def progress_line(done: int, total: int, seconds_per_trial: float | None, rate: Rate, width: int = 20) -> str:
    """'[#######.............]  7/15  ETA 0:24  grasped 6/7 = 86% [49, 97]' (a Wilson 95% interval)."""
    filled = round(width * done / total) if total else width
    bar = "#" * filled + "." * (width - filled)
    eta = ""
    if seconds_per_trial is not None and done < total:
        left = round(seconds_per_trial * (total - done))
        eta = f"  ETA {left // 60}:{left % 60:02d}"
    line = f"[{bar}] {done:>{len(str(total))}}/{total}{eta}"
    if rate.n:
        low, high = rate.interval
        line += f"  grasped {rate.successes}/{rate.n} = {100 * rate.successes / rate.n:.0f}% [{100 * low:.0f}, {100 * high:.0f}]"
    return line
