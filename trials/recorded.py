"""One trial's recording read back once, as what export and labelling need.

The frame, instruction, grounded mask and grasp are read as ``ogrg replay`` reads them
(``ogrg_robot.replay``); the measured joint trajectory and, in simulation, the objects' recorded
points and poses come from the same file, so each recording is decoded only once.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ogrg_robot import record as R
from ogrg_robot.hardware import RGBDFrame
from ogrg_robot.perception import PixelGrasp


@dataclass
class RecordedObject:
    """A simulated object as the recording holds it: its points (object frame) and pose when the frame was taken."""

    instance_id: int
    name: str
    T_base_object: np.ndarray
    points: np.ndarray  # (N, 3), object frame


@dataclass
class RecordedTrial:
    trial_id: str
    frame: RGBDFrame
    instruction: str
    kind: str | None
    mask: np.ndarray | None  # the grounded mask (None: the trial stopped before grounding)
    grasp: PixelGrasp | None
    verdict: dict | None
    joint_times: np.ndarray  # (T,) s on the trial timeline
    joints: np.ndarray  # (T, 7) measured, radians
    objects: list[RecordedObject] = field(default_factory=list)


def _series(recording, entity: str) -> tuple[np.ndarray, np.ndarray]:
    rows = [(t, float(v.as_py()[0])) for t, v in recording.column(entity, "Scalars:scalars") if t is not None]
    if not rows:
        return np.zeros(0), np.zeros(0)
    times, values = zip(*rows)
    return np.asarray(times), np.asarray(values)


def read_trial(path: str | Path) -> RecordedTrial:
    """The recording at ``path``; OgrgError (one line naming the file) when it is missing, corrupt or has no frame."""
    from ogrg_robot.replay import RecordingFile, _json, recorded_inputs

    recording = RecordingFile(path)
    inputs = recorded_inputs(recording)
    # The measured trajectory: joint k's samples share their stamps (one log call per batch of states).
    series = [_series(recording, R.joint_entity(R.MEASURED_JOINTS, k)) for k in range(R.N_ARM_JOINTS)]
    n = min(len(s[0]) for s in series)
    joint_times = series[0][0][:n] if n else np.zeros(0)
    joints = np.stack([s[1][:n] for s in series], axis=1) if n else np.zeros((0, R.N_ARM_JOINTS))
    return RecordedTrial(
        trial_id=recording.recording_id, frame=inputs.frame, instruction=inputs.instruction, kind=inputs.kind,
        mask=inputs.mask, grasp=inputs.grasp,
        verdict=_json(recording.text(R.VERDICT)), joint_times=joint_times, joints=joints,
        objects=_objects(recording))


def _objects(recording) -> list[RecordedObject]:
    """The simulated objects the recording logged (none on a real rig): ``world/objects/<name>_<id>``."""
    prefix = "/" + R.OBJECTS + "/"
    found = []
    for entity in recording.entities:
        rest = entity[len(prefix):] if entity.startswith(prefix) else ""
        if not rest or "/" in rest:
            continue
        name, _, number = rest.rpartition("_")
        points = recording.first(f"{entity}/points", "Points3D:positions")
        translation = recording.first(entity, "Transform3D:translation")
        if not number.isdigit() or points is None or translation is None:
            continue
        T = np.eye(4)
        T[:3, 3] = translation[1].as_py()[0]
        rotation = recording.first(entity, "Transform3D:mat3x3")
        if rotation is not None:
            T[:3, :3] = np.asarray(rotation[1].as_py()[0], dtype=float).reshape(3, 3).T
        found.append(RecordedObject(int(number), name, T, np.asarray(points[1].as_py(), dtype=float).reshape(-1, 3)))
    return found
