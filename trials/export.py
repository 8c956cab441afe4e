"""The ledger as a CSV file, one row per trial, every column (JSON columns as JSON text, labels as 0/1)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from ogrg_robot.errors import OgrgError
from trials.ledger import BOOL_COLUMNS, COLUMNS, JSON_COLUMNS


def _cell(column: str, value: object) -> object:
    if value is None:
        return ""
    if column in JSON_COLUMNS:
        return json.dumps(value, sort_keys=True)
    if column in BOOL_COLUMNS:
        return int(bool(value))
    return value


def write_csv(rows: list[dict], path: Path) -> int:
    """Write ``rows`` (``Ledger.rows``) to ``path``; returns how many."""
    try:
        with open(path, "w", newline="") as out:
            writer = csv.writer(out)
            writer.writerow(list(COLUMNS))
            for row in rows:
                writer.writerow([_cell(c, row.get(c)) for c in COLUMNS])
    except OSError as exc:
        raise OgrgError(f"cannot write {path} ({exc.strerror}): give another path to --csv") from exc
    return len(rows)
