"""Where runtime outputs live: one data directory, never the source tree."""

from __future__ import annotations

import os
from pathlib import Path

from ogrg_robot.errors import OgrgError

ENV_VAR = "OGRG_DATA_DIR"


def data_dir(override: str | os.PathLike | None = None) -> Path:
    """The data directory: the CLI option, else $OGRG_DATA_DIR, else ~/.local/share/ogrg."""
    if override is not None:
        path = Path(override)
    elif os.environ.get(ENV_VAR):
        path = Path(os.environ[ENV_VAR])
    else:
        path = Path.home() / ".local" / "share" / "ogrg"
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:  # one line, not a traceback: nothing can be recorded there
        raise OgrgError(f"the data directory {path} cannot be created ({exc.strerror}): give a writable one with "
                        f"--data-dir or ${ENV_VAR}") from exc
    return path


def ledger_path(root: Path) -> Path:
    return root / "ledger.sqlite"


def recordings_dir(root: Path) -> Path:
    path = root / "recordings"
    path.mkdir(parents=True, exist_ok=True)
    return path


def calibrations_dir(root: Path) -> Path:
    path = root / "calibrations"
    path.mkdir(parents=True, exist_ok=True)
    return path
