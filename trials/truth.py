"""Labels from simulated ground truth, read from the trial's own recording.

A simulated trial records its verdict from ground truth (``trial/verdict``: grounding_correct,
grasp_success) and each object's points and pose (``world/objects/<name>_<id>``). The object the
instruction names is resolved as the loop resolves it (``language.resolve`` on the objects and
their positions), and its mask is rebuilt by projecting its recorded points (every 4th pixel of
the frame) back into the image and spreading each to its 4 x 4 cell, kept to the pixels that stand
above the table.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ogrg_robot import record as R
from ogrg_robot.errors import OgrgError
from ogrg_robot.perception import SceneObject
from trials.objects import ABOVE_TABLE_M, height_above_table
from trials.recorded import RecordedTrial


@dataclass(frozen=True)
class TruthLabel:
    grounding_correct: bool | None
    grasp_success: bool | None
    target: int  # the instance the instruction names
    mask: np.ndarray  # its pixels in the recorded frame


def object_masks(trial: RecordedTrial) -> dict[int, np.ndarray]:
    """Each recorded object's pixels in the recorded frame."""
    frame, stride = trial.frame, R.POINT_STRIDE
    h, w = frame.depth.shape
    gh, gw = (h + stride - 1) // stride, (w + stride - 1) // stride
    grid = np.full((gh, gw), -1, np.int64)
    T_camera_base = np.linalg.inv(frame.T_base_camera)
    k = frame.intrinsics
    for obj in trial.objects:
        base = obj.points @ obj.T_base_object[:3, :3].T + obj.T_base_object[:3, 3]
        cam = base @ T_camera_base[:3, :3].T + T_camera_base[:3, 3]
        cam = cam[cam[:, 2] > 0]
        u = np.rint((k.fx * cam[:, 0] / cam[:, 2] + k.cx) / stride).astype(int)
        v = np.rint((k.fy * cam[:, 1] / cam[:, 2] + k.cy) / stride).astype(int)
        inside = (u >= 0) & (u < gw) & (v >= 0) & (v < gh)
        grid[v[inside], u[inside]] = obj.instance_id
    rows = np.clip(np.rint(np.arange(h) / stride).astype(int), 0, gh - 1)
    cols = np.clip(np.rint(np.arange(w) / stride).astype(int), 0, gw - 1)
    full = grid[rows[:, None], cols[None, :]]
    height, valid = height_above_table(frame)
    full = np.where(valid & (height > ABOVE_TABLE_M), full, -1)
    return {obj.instance_id: full == obj.instance_id for obj in trial.objects}


def truth_label(trial: RecordedTrial) -> TruthLabel:
    """The ground-truth labels of a simulated trial; OgrgError when the recording holds no ground truth."""
    from ogrg_robot.language import resolve

    verdict = trial.verdict or {}
    if not trial.objects or (verdict.get("grounding_correct") is None and verdict.get("grasp_success") is None):
        raise OgrgError(f"trial {trial.trial_id} holds no ground truth (it did not run in simulation): label it "
                        "with --grounded/--grasped, or name the right object with --object N")
    objects = [SceneObject(o.instance_id, o.name, (float(o.T_base_object[0, 3]), float(o.T_base_object[1, 3]),
                                                 float(o.T_base_object[2, 3]))) for o in trial.objects]
    target = resolve(trial.instruction, objects)
    mask = object_masks(trial)[target]
    if not mask.any():
        raise OgrgError(f"trial {trial.trial_id}: the object the instruction names (instance {target}) is not "
                        "visible in the recorded frame, so it has no mask to learn from")
    return TruthLabel(verdict.get("grounding_correct"), verdict.get("grasp_success"), target, mask)
