"""The trial ledger: one SQLite row per trial, written before the first motion.

Every write is one short ``BEGIN IMMEDIATE`` transaction on its own connection, in WAL
mode with a busy timeout, so several processes (two rigs, a labelling session and a
report) can use one ledger at once without losing rows. A row stays ``running`` only
while its process lives: opening the ledger marks the rows of dead processes on this host
``aborted`` ("never missing": a crash or a kill still leaves its row).
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
import socket
import sqlite3
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Iterator

from ogrg_robot.errors import OgrgError

# running: under way; done: ran to its end (the labels say how it went); failed: ended before any motion
# (no object found, no grasp, no safe plan, bad input); aborted: stopped (Ctrl-C, a driver fault, a dead process)
STATUSES = ("running", "done", "failed", "aborted")
FINISHED = ("done", "failed")  # what reports count
BUSY_TIMEOUT_MS = 30_000
BUSY_TIMEOUT_ENV = "OGRG_LEDGER_BUSY_TIMEOUT_S"  # how long to wait for another process's write lock (default 30 s)

# column -> SQL type; the order is the table's
COLUMNS: dict[str, str] = {
    "id": "TEXT PRIMARY KEY",
    "started_at": "TEXT NOT NULL",  # ISO 8601, UTC
    "finished_at": "TEXT",
    "status": "TEXT NOT NULL",  # one of STATUSES
    "rig": "TEXT",
    "operator": "TEXT",
    "method": "TEXT",  # e.g. "ogrg", "ogrg-nodepth", "etrg"
    "checkpoint_hash": "TEXT",
    "instruction": "TEXT",
    "instruction_kind": "TEXT",  # e.g. "attribute", "spatial"
    "scene_id": "TEXT",
    "predicted_target": "TEXT",
    "target_name": "TEXT",
    "grounding_correct": "INTEGER",  # NULL unknown, 0, 1
    "grasp_success": "INTEGER",  # NULL unknown, 0, 1
    "failure_reason": "TEXT",
    "phase_durations": "TEXT",  # JSON object: phase -> seconds
    "recording_path": "TEXT",
    "pid": "INTEGER",
    "host": "TEXT",
    # Added beyond the list: pid reuse guard and label provenance.
    "proc_start": "TEXT",  # the process's start time in clock ticks (Linux), to tell a reused pid
    "label_source": "TEXT",  # "ground_truth" (sim), "operator" (prompt), "label" (ogrg trials label)
    "labelled_at": "TEXT",
    "extra": "TEXT",  # JSON object for anything else a caller wants kept
    "session_id": "TEXT",  # the session the trial ran in (trials.sessions), if any
    "session_slot": "TEXT",  # which trial of the session's plan it was (ogrg_robot.session.Slot.key)
    # The operator's (or ground truth's) correction of a wrong grounding: the right object's mask, an .npz beside
    # the recording (trials.label), and what named it ("object 3 on <picture>", "ground truth instance 5").
    "correction_path": "TEXT",
    "correction_note": "TEXT",
}
BOOL_COLUMNS = ("grounding_correct", "grasp_success")
JSON_COLUMNS = ("phase_durations", "extra")
_WRITABLE = set(COLUMNS) - {"id", "started_at", "pid", "host", "proc_start"}


class LedgerError(OgrgError):
    """The ledger cannot be read or written: a trial must not start (it could not be recorded)."""


def ledger_problem(path: Path, exc: BaseException) -> LedgerError:
    """One line naming the file, what is wrong and what to do."""
    text = str(exc)
    if isinstance(exc, sqlite3.DatabaseError) and ("not a database" in text or "malformed" in text):
        return LedgerError(f"the ledger {path} is damaged ({text}): move it aside (mv {path} {path}.damaged) and "
                           f"run again to start a new one")
    if "locked" in text or "busy" in text:
        return LedgerError(f"the ledger {path} is locked by another process ({text}): let it finish or stop it "
                           f"(fuser {path} shows which), then run again")
    return LedgerError(f"the ledger {path} cannot be written ({text}): make its folder writable, or give another "
                       f"data directory with --data-dir")


def utc_now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds")


def new_trial_id() -> str:
    """Sortable and unique across processes: UTC time to the millisecond plus 6 random hex digits."""
    now = datetime.now(timezone.utc)
    return now.strftime("%Y%m%dT%H%M%S") + f"{now.microsecond // 1000:03d}-" + secrets.token_hex(3)


def _proc_start(pid: int) -> str | None:
    """Field 22 of /proc/PID/stat (start time since boot); None where /proc is absent."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return stat.rsplit(")", 1)[1].split()[19]


def pid_alive(pid: int, proc_start: str | None = None) -> bool:
    """Whether process ``pid`` runs (and is the same process, when its start time is known)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # it exists, owned by someone else
    if proc_start is not None:
        now = _proc_start(pid)
        if now is not None and now != proc_start:
            return False  # the pid was reused by another process
    return True


def _encode(column: str, value: Any) -> Any:
    if column in BOOL_COLUMNS:
        return None if value is None else int(bool(value))
    if column in JSON_COLUMNS:
        return None if value is None else (value if isinstance(value, str) else json.dumps(value, sort_keys=True))
    if isinstance(value, Path):
        return str(value)
    return value


def _decode(row: sqlite3.Row) -> dict:
    out = dict(row)
    for column in JSON_COLUMNS:
        if out.get(column):
            out[column] = json.loads(out[column])
    for column in BOOL_COLUMNS:
        if out.get(column) is not None:
            out[column] = bool(out[column])
    return out


class Ledger:
    """The trial table in one SQLite file. Safe to use from several processes at once."""

    def __init__(self, path: str | Path, reap: bool = True, busy_timeout_s: float | None = None):
        self.path = Path(path)
        if busy_timeout_s is None:
            busy_timeout_s = float(os.environ.get(BUSY_TIMEOUT_ENV, BUSY_TIMEOUT_MS / 1000))
        self.busy_timeout_s = busy_timeout_s
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ledger_problem(self.path, exc) from exc
        self.host = socket.gethostname()
        with self._connect() as conn:
            mode = conn.execute("PRAGMA journal_mode=WAL").fetchone()[0]
            if mode.lower() != "wal":  # e.g. a network file system: still correct, only slower
                conn.execute("PRAGMA journal_mode=DELETE")
        with self._write() as conn:
            columns = ", ".join(f"{name} {kind}" for name, kind in COLUMNS.items())
            conn.execute(f"CREATE TABLE IF NOT EXISTS trials ({columns})")
            have = {r["name"] for r in conn.execute("PRAGMA table_info(trials)")}
            for name, kind in COLUMNS.items():  # an older ledger gains new columns
                if name not in have:
                    conn.execute(f"ALTER TABLE trials ADD COLUMN {name} {kind.replace('PRIMARY KEY', '')}")
            conn.execute("CREATE INDEX IF NOT EXISTS trials_started ON trials(started_at)")
        if reap:
            self.reap_dead()

    # -- connections ------------------------------------------------------------------------

    @contextlib.contextmanager
    def _connect(self) -> Iterator[sqlite3.Connection]:
        """A connection; a damaged, locked or unwritable file becomes one ``LedgerError`` line (a duplicate id's
        IntegrityError is the caller's to word)."""
        try:
            conn = sqlite3.connect(self.path, timeout=self.busy_timeout_s, isolation_level=None)
        except sqlite3.Error as exc:
            raise ledger_problem(self.path, exc) from exc
        try:
            conn.row_factory = sqlite3.Row
            conn.execute(f"PRAGMA busy_timeout={int(self.busy_timeout_s * 1000)}")
            yield conn
        except sqlite3.IntegrityError:
            raise
        except sqlite3.DatabaseError as exc:
            raise ledger_problem(self.path, exc) from exc
        finally:
            conn.close()

    @contextlib.contextmanager
    def _write(self) -> Iterator[sqlite3.Connection]:
        """One short write transaction; IMMEDIATE takes the write lock up front (no upgrade deadlock)."""
        with self._connect() as conn:
            for attempt in range(5):
                try:
                    conn.execute("BEGIN IMMEDIATE")
                    break
                except sqlite3.OperationalError as exc:  # busy beyond the timeout: back off and retry
                    if "locked" not in str(exc) or attempt == 4:
                        raise
                    time.sleep(0.05 * (attempt + 1))
            try:
                yield conn
            except BaseException:
                conn.execute("ROLLBACK")
                raise
            else:
                conn.execute("COMMIT")

    # -- writes -----------------------------------------------------------------------------

    @staticmethod
    def _check(fields: dict) -> None:
        unknown = set(fields) - _WRITABLE
        if unknown:
            raise ValueError(f"unknown ledger fields {sorted(unknown)}; known: {sorted(_WRITABLE)}")
        status = fields.get("status")
        if status is not None and status not in STATUSES:
            raise ValueError(f"status must be one of {STATUSES}, not {status!r}")

    def start(self, trial_id: str | None = None, **fields: Any) -> str:
        """Insert a ``running`` row for this process; returns the trial id. Call before any motion."""
        self._check(fields)
        trial_id = trial_id or new_trial_id()
        pid = os.getpid()
        row = {
            "id": trial_id, "started_at": utc_now(), "status": "running",
            "pid": pid, "host": self.host, "proc_start": _proc_start(pid),
            **{k: _encode(k, v) for k, v in fields.items() if k != "status"},
        }
        names = ", ".join(row)
        marks = ", ".join("?" for _ in row)
        try:
            with self._write() as conn:
                conn.execute(f"INSERT INTO trials ({names}) VALUES ({marks})", list(row.values()))
        except sqlite3.IntegrityError as exc:
            raise OgrgError(f"trial id {trial_id!r} is already in the ledger {self.path}; use a new id") from exc
        return trial_id

    def update(self, trial_id: str, **fields: Any) -> None:
        """Set some columns of an existing row (e.g. the recording path once it is known)."""
        self._check(fields)
        if not fields:
            return
        sets = ", ".join(f"{k} = ?" for k in fields)
        with self._write() as conn:
            cursor = conn.execute(f"UPDATE trials SET {sets} WHERE id = ?", [*(_encode(k, v) for k, v in fields.items()), trial_id])
            if cursor.rowcount == 0:
                raise self._unknown(trial_id)

    def finish(self, trial_id: str, **fields: Any) -> None:
        """Complete a trial: status ``done`` (or ``failed``, given), finished_at now, and the outcome fields."""
        fields.setdefault("status", "done")
        fields.setdefault("finished_at", utc_now())
        self.update(trial_id, **fields)

    def abort(self, trial_id: str, reason: str) -> bool:
        """Mark a running trial ``aborted`` with its reason; False if it had already ended."""
        with self._write() as conn:
            cursor = conn.execute(
                "UPDATE trials SET status = 'aborted', failure_reason = ?, finished_at = ? "
                "WHERE id = ? AND status = 'running'",
                (reason, utc_now(), trial_id),
            )
            if cursor.rowcount:
                return True
            if conn.execute("SELECT 1 FROM trials WHERE id = ?", (trial_id,)).fetchone() is None:
                raise self._unknown(trial_id)
            return False

    def label(self, trial_id: str, grounded: bool | None, grasped: bool | None, source: str = "label") -> dict:
        """Set or correct the outcome labels; None leaves a label as it is. Returns the row."""
        trial_id = self._resolve_id(trial_id)
        fields: dict[str, Any] = {}
        if grounded is not None:
            fields["grounding_correct"] = grounded
        if grounded:  # the grounding was right after all: an earlier correction no longer holds
            fields.update(correction_path=None, correction_note=None)
        if grasped is not None:
            fields["grasp_success"] = grasped
        if fields:
            self.update(trial_id, **fields, label_source=source, labelled_at=utc_now())
        return self.get(trial_id)

    def correct(self, trial_id: str, mask_path: str | Path, note: str, source: str = "label",
                grasped: bool | None = None) -> dict:
        """Record that the grounding was wrong and which object was right (its mask saved at ``mask_path``);
        ``grasped`` None leaves the grasp label as it is. Returns the row."""
        trial_id = self._resolve_id(trial_id)
        fields: dict[str, Any] = {"grounding_correct": False, "correction_path": str(mask_path),
                                  "correction_note": note, "label_source": source, "labelled_at": utc_now()}
        if grasped is not None:
            fields["grasp_success"] = grasped
        self.update(trial_id, **fields)
        return self.get(trial_id)

    def reap_dead(self) -> list[str]:
        """Mark ``running`` rows of dead processes on this host ``aborted``; returns their ids."""
        with self._connect() as conn:
            rows = conn.execute(
                "SELECT id, pid, proc_start FROM trials WHERE status = 'running' AND host = ?", (self.host,)
            ).fetchall()
        dead = [r["id"] for r in rows if r["pid"] is None or not pid_alive(int(r["pid"]), r["proc_start"])]
        for trial_id in dead:
            with self._write() as conn:
                conn.execute(
                    "UPDATE trials SET status = 'aborted', finished_at = ?, "
                    "failure_reason = COALESCE(failure_reason, 'process died while the trial was running') "
                    "WHERE id = ? AND status = 'running'",
                    (utc_now(), trial_id),
                )
        return dead

    # -- reads ------------------------------------------------------------------------------

    def _unknown(self, trial_id: str) -> OgrgError:
        return OgrgError(f"no trial {trial_id!r} in the ledger {self.path}: `ogrg trials list` shows the ids")

    def _resolve_id(self, trial_id: str) -> str:
        """An exact id, or a unique prefix of one (ids are long)."""
        with self._connect() as conn:
            if conn.execute("SELECT 1 FROM trials WHERE id = ?", (trial_id,)).fetchone():
                return trial_id
            escaped = trial_id.replace("\\", "\\\\").replace("%", "\\%").replace("_", "\\_")
            matches = [r["id"] for r in conn.execute("SELECT id FROM trials WHERE id LIKE ? ESCAPE '\\' LIMIT 2", (escaped + "%",))]
        if len(matches) == 1:
            return matches[0]
        if matches:
            raise OgrgError(f"trial id prefix {trial_id!r} is ambiguous in {self.path}: give more characters")
        raise self._unknown(trial_id)

    def get(self, trial_id: str) -> dict:
        """The row of one trial (an exact id or a unique prefix); OgrgError if there is none."""
        trial_id = self._resolve_id(trial_id)
        with self._connect() as conn:
            return _decode(conn.execute("SELECT * FROM trials WHERE id = ?", (trial_id,)).fetchone())

    def rows(self, limit: int | None = None, newest_first: bool = False, **filters: Any) -> list[dict]:
        """Rows whose columns equal the filters (None matches NULL; a list or tuple matches any)."""
        unknown = set(filters) - set(COLUMNS)
        if unknown:
            raise ValueError(f"unknown ledger columns {sorted(unknown)}")
        where, args = [], []
        for column, value in filters.items():
            if value is None:
                where.append(f"{column} IS NULL")
            elif isinstance(value, (list, tuple, set)):
                values = [_encode(column, v) for v in value]
                where.append(f"{column} IN ({', '.join('?' for _ in values)})")
                args.extend(values)
            else:
                where.append(f"{column} = ?")
                args.append(_encode(column, value))
        sql = "SELECT * FROM trials"
        if where:
            sql += " WHERE " + " AND ".join(where)
        order = "DESC" if newest_first else "ASC"
        sql += f" ORDER BY started_at {order}, id {order}"
        if limit is not None:
            sql += f" LIMIT {int(limit)}"
        with self._connect() as conn:
            return [_decode(r) for r in conn.execute(sql, args)]

    def __len__(self) -> int:
        with self._connect() as conn:
            return int(conn.execute("SELECT COUNT(*) FROM trials").fetchone()[0])
