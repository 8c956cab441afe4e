"""Labelling a trial in seconds: from ground truth (simulation), or by the right object's number on a picture.

A correction is the right object's mask, saved as ``<recording>.correction.npz`` beside the recording
(key ``mask``), its path in the ledger (``correction_path``), so it outlives the process.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ogrg_robot.errors import OgrgError
from trials.ledger import Ledger
from trials.objects import outlined_picture, segment_objects
from trials.recorded import RecordedTrial, read_trial


def _recording(ledger: Ledger, trial_id: str) -> tuple[dict, RecordedTrial]:
    row = ledger.get(trial_id)
    if not row.get("recording_path"):
        raise OgrgError(f"trial {row['id']} has no recording: there is no frame to label from")
    return row, read_trial(row["recording_path"])


def picture_path(recording_path: str | Path) -> Path:
    return Path(recording_path).with_suffix(".objects.png")


def correction_path(recording_path: str | Path) -> Path:
    return Path(recording_path).with_suffix(".correction.npz")


def save_mask(path: Path, mask: np.ndarray) -> Path:
    tmp = path.with_suffix(".tmp.npz")
    try:
        np.savez_compressed(tmp, mask=np.asarray(mask, bool))
        tmp.replace(path)
    except OSError as exc:
        raise OgrgError(f"cannot write the corrected mask {path} ({exc.strerror}): make the recordings folder "
                        "writable") from exc
    return path


def load_mask(path: str | Path) -> np.ndarray:
    """A stored correction; OgrgError naming the file when it is missing or unreadable."""
    try:
        with np.load(path) as data:
            return np.asarray(data["mask"], bool)
    except (OSError, KeyError, ValueError) as exc:
        raise OgrgError(f"the corrected mask {path} cannot be read ({exc}): label the trial again with --object N")


def objects_picture(ledger: Ledger, trial_id: str) -> tuple[Path, int]:
    """Save the trial's frame with its objects outlined and numbered beside the recording; (path, how many)."""
    row, trial = _recording(ledger, trial_id)
    masks = segment_objects(trial.frame)
    path = outlined_picture(trial.frame, masks, picture_path(row["recording_path"]), highlight=trial.mask)
    return path, len(masks)


def correct_by_number(ledger: Ledger, trial_id: str, number: int, grasped: bool | None = None) -> dict:
    """The operator names the right object by its number on ``objects_picture``: its mask becomes the correction."""
    row, trial = _recording(ledger, trial_id)
    masks = segment_objects(trial.frame)
    picture = outlined_picture(trial.frame, masks, picture_path(row["recording_path"]), highlight=trial.mask)
    if not 1 <= number <= len(masks):
        raise OgrgError(f"--object {number}: the picture {picture} numbers {len(masks)} objects (1..{len(masks)}); "
                        "give one of those numbers")
    path = save_mask(correction_path(row["recording_path"]), masks[number - 1])
    return ledger.correct(row["id"], path, f"object {number} on {picture}", source="label", grasped=grasped)


def label_from_truth(ledger: Ledger, trial_id: str) -> dict:
    """Label a simulated trial from the ground truth in its recording; a wrong grounding gets the true mask."""
    from trials.truth import truth_label

    row, trial = _recording(ledger, trial_id)
    truth = truth_label(trial)
    if truth.grounding_correct is False:
        path = save_mask(correction_path(row["recording_path"]), truth.mask)
        return ledger.correct(row["id"], path, f"ground truth instance {truth.target}", source="ground_truth",
                              grasped=truth.grasp_success)
    return ledger.label(row["id"], grounded=truth.grounding_correct, grasped=truth.grasp_success,
                        source="ground_truth")
