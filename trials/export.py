"""The ledger out of SQLite: as a CSV file (one row per trial), and its labelled trials as training samples.

``write_csv``: every column (JSON columns as JSON text, labels as 0/1), for ``ogrg trials list --csv``.
``export_trials``: ``ogrg trials export``, each labelled trial as a scene file ``ogrg train --data`` reads (the
layout of ``ogrg collect``), or as a LeRobotDataset v3 episode (trials.lerobot).
"""

from __future__ import annotations

import csv
import json
import math
import os
import warnings
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np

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


# --- training samples from labelled trials ---------------------------------------------------------------------

FORMATS = ("ogrg", "lerobot")
MANIFEST = "export.json"
N_ROTATIONS = 6  # the MGN's orientations, 30 degrees apart (as ogrg_robot.sim.collect)
GROUNDED_ID, CORRECTED_ID = 1, 2  # the ids of the grounded and the corrected mask in an exported scene


class SkippedTrial(UserWarning):
    """A labelled trial that could not be exported (its recording or correction is missing or corrupt)."""


@dataclass
class TrialSample:
    """One labelled trial as a training sample."""

    row: dict
    trial: Any  # trials.recorded.RecordedTrial
    correction: np.ndarray | None  # the right object's mask, where the operator (or ground truth) corrected it

    @property
    def confirmed(self) -> bool:
        return self.row.get("grounding_correct") is True and self.trial.mask is not None

    @property
    def rga_target(self) -> int | None:
        """Which mask teaches the grounder: the confirmed grounded one, the correction, or none."""
        if self.correction is not None:
            return CORRECTED_ID
        return GROUNDED_ID if self.confirmed else None

    @property
    def grasp_record(self) -> list[float] | None:
        """(u, v, rotation, label, mask id) of the executed grasp, the MGN's training record: only where the
        grasp's outcome speaks for the mask it was conditioned on (a grasp on a wrong object says nothing
        about how to grasp it)."""
        grasp, success = self.trial.grasp, self.row.get("grasp_success")
        if grasp is None or success is None or self.trial.mask is None or self.row.get("grounding_correct") is False:
            return None
        k = int(round(float(grasp.angle) / math.radians(30))) % N_ROTATIONS
        return [float(grasp.u), float(grasp.v), float(k), float(bool(success)), float(GROUNDED_ID)]


@dataclass
class ExportResult:
    written: int
    out: Path
    skipped: list[tuple[str, str]] = field(default_factory=list)  # (trial id, why)
    seconds: float = 0.0
    # Grounded on the wrong object and never corrected: exported for their frame, they teach the grounder nothing.
    uncorrected: list[str] = field(default_factory=list)


def labelled(row: dict) -> bool:
    """Whether a ledger row carries a label (an unlabelled trial is never exported)."""
    return row.get("grounding_correct") is not None or row.get("grasp_success") is not None


def parse_since(text: str | None) -> str | None:
    """--since as an ISO date (or date and time); the ledger's UTC times compare as text."""
    if text is None:
        return None
    try:
        return datetime.fromisoformat(text).isoformat()
    except ValueError:
        raise OgrgError(f"--since takes a date like 2026-12-01 (or 2026-12-01T14:00), not {text!r}") from None


def select_rows(rows: list[dict], rig: str | None = None, since: str | None = None) -> list[dict]:
    since = parse_since(since)
    return [r for r in rows if labelled(r) and (rig is None or r.get("rig") == rig)
            and (since is None or (r.get("started_at") or "") >= since)]


def load_samples(rows: list[dict], skipped: list[tuple[str, str]]) -> list[TrialSample]:
    """The labelled rows' recordings; a missing or corrupt one is skipped with a warning naming the trial."""
    from trials.label import load_mask
    from trials.recorded import read_trial

    samples = []
    for row in rows:
        try:
            if not row.get("recording_path"):
                raise OgrgError("it has no recording")
            trial = read_trial(row["recording_path"])
            correction = load_mask(row["correction_path"]) if row.get("correction_path") else None
            if correction is not None and correction.shape != trial.frame.depth.shape:
                raise OgrgError(f"its corrected mask {row['correction_path']} does not match the frame's size")
        except OgrgError as exc:
            skipped.append((row["id"], str(exc)))
            warnings.warn(f"trial {row['id']} skipped: {exc}", SkippedTrial, stacklevel=2)
            continue
        samples.append(TrialSample(row, trial, correction))
    return samples


def scene_arrays(sample: TrialSample) -> dict[str, Any]:
    """The npz arrays of one trial, with the keys of ``ogrg collect``'s scenes (ogrg_robot.sim.collect) plus the
    trial's own: ``masks`` (the grounded mask, then any correction: the ids the instructions and grasps name),
    ``trial_id``, ``grounding_confirmed``, ``grasp`` (u, v, angle, width, depth)."""
    trial = sample.trial
    shape = trial.frame.depth.shape
    masks = [np.zeros(shape, bool) if trial.mask is None else trial.mask]
    if sample.correction is not None:
        masks.append(sample.correction)
    segmentation = np.full(shape, -1, np.int32)
    for i, mask in enumerate(masks, 1):
        segmentation[mask] = i
    target = sample.rga_target
    instructions = [] if target is None or not trial.instruction else [
        {"text": trial.instruction, "kind": trial.kind or sample.row.get("instruction_kind") or "",
         "target": target, "reference": None}]
    grasp = sample.grasp_record
    g = trial.grasp
    return {
        "rgb": trial.frame.rgb,
        "depth": trial.frame.depth.astype(np.float32),
        "segmentation": segmentation,
        "K": trial.frame.intrinsics.K,
        "T_base_camera": trial.frame.T_base_camera,
        "objects": np.array(json.dumps([])),
        "instructions": np.array(json.dumps(instructions)),
        "grasps": np.array([grasp] if grasp else [], dtype=np.float32).reshape(-1, 5),
        "background": np.int32(-1),
        "domain": np.array("trials"),
        "masks": np.stack(masks).astype(np.uint8),
        "trial_id": np.array(sample.row["id"]),
        "grounding_confirmed": np.array(sample.confirmed),
        "grasp": np.array([] if g is None else [g.u, g.v, g.angle, g.width, g.depth], dtype=np.float64),
    }


def _prepare_out(out: Path, fmt: str) -> None:
    """An empty folder, or an earlier export's (replaced); never a folder of something else."""
    import shutil

    if out.exists() and any(out.iterdir()):
        if not (out / MANIFEST).is_file():
            raise OgrgError(f"{out} is not empty and holds no earlier export ({MANIFEST}): give a new folder")
        for child in out.iterdir():
            if child.is_dir():
                shutil.rmtree(child)
            else:
                child.unlink()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OgrgError(f"cannot create {out} ({exc.strerror}): give a writable folder") from exc


def export_trials(rows: list[dict], out: Path, fmt: str = "ogrg", rig: str | None = None,
                  since: str | None = None) -> ExportResult:
    """Each labelled row (``Ledger.rows``) of ``rig`` started at or after ``since`` as a training sample in ``out``."""
    import time

    if fmt not in FORMATS:
        raise OgrgError(f"--format takes {' or '.join(FORMATS)}, not {fmt!r}")
    start = time.monotonic()
    chosen = select_rows(rows, rig, since)
    if not chosen:
        raise OgrgError("no labelled trials match (unlabelled trials are never exported): label them with "
                        "`ogrg trials label ID`, or check --rig and --since")
    out = Path(out)
    _prepare_out(out, fmt)
    result = ExportResult(written=0, out=out)
    samples = load_samples(chosen, result.skipped)
    result.uncorrected = [s.row["id"] for s in samples if s.row.get("grounding_correct") is False
                          and s.correction is None]
    entries: list[dict] = []
    if fmt == "ogrg":
        from ogrg_robot.sim.collect import scene_path

        for index, sample in enumerate(samples):
            path = scene_path(out, index)
            tmp = path.with_suffix(".tmp.npz")
            np.savez_compressed(tmp, **scene_arrays(sample))
            os.replace(tmp, path)
            entries.append(_entry(sample, path.name))
    else:
        from trials.lerobot import write_lerobot

        for sample in write_lerobot(out, samples, result.skipped):
            entries.append(_entry(sample, None))
    result.written = len(entries)
    (out / MANIFEST).write_text(json.dumps({"format": fmt, "trials": entries,
                                            "skipped": [{"trial_id": t, "why": w} for t, w in result.skipped]},
                                           indent=1))
    result.seconds = time.monotonic() - start
    return result


def _entry(sample: TrialSample, file: str | None) -> dict:
    return {"trial_id": sample.row["id"], "file": file, "rga_target": sample.rga_target,
            "grounding_confirmed": sample.confirmed, "corrected": sample.correction is not None,
            "grasp_success": sample.row.get("grasp_success")}
