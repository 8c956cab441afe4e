"""Labelled trials as a LeRobotDataset v3.0, written with pyarrow (lerobot itself cannot be installed beside this
project: its last release for Python 3.11 pins an older torch and rerun).

The layout (LeRobot's ``CODEBASE_VERSION = "v3.0"``):

    meta/info.json                              version, fps, path templates, features
    meta/stats.json                             min/max/mean/std/count of the numeric features
    meta/tasks.parquet                          one row per task (the instruction), indexed by its text
    meta/episodes/chunk-000/file-000.parquet    one row per episode (a trial): length, tasks, where its rows are
    data/chunk-000/file-000.parquet             one row per frame of every episode

An episode is a trial's measured joint trajectory, resampled at ``FPS``; every frame carries the trial's camera
frame as images (``observation.images.rgb``; ``observation.images.depth``, a 16-bit PNG in millimetres): a trial
has one camera frame, taken before the arm moved. Identical image bytes are dictionary-encoded by parquet, so
repeating them costs little. The episode rows also carry the trial's grasp and labels (``ogrg/...`` columns).
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ogrg_robot.errors import OgrgError

if TYPE_CHECKING:
    from trials.export import TrialSample

CODEBASE_VERSION = "v3.0"
FPS = 10
CHUNKS_SIZE = 1000
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
JOINT_NAMES = [f"panda_joint{k}" for k in range(1, 8)]
RGB_KEY, DEPTH_KEY = "observation.images.rgb", "observation.images.depth"


def _png(image: np.ndarray) -> bytes:
    import cv2

    ok, data = cv2.imencode(".png", image)
    if not ok:
        raise OgrgError("could not encode a frame as PNG")
    return data.tobytes()


def _trajectory(sample: TrialSample) -> tuple[np.ndarray, np.ndarray]:
    """(timestamps from 0, (T, 7) joints) at ``FPS``, from the measured samples."""
    t, q = sample.trial.joint_times, sample.trial.joints
    span = float(t[-1] - t[0])
    times = np.arange(int(np.floor(span * FPS)) + 1) / FPS
    states = np.stack([np.interp(times + t[0], t, q[:, k]) for k in range(q.shape[1])], axis=1)
    return times.astype(np.float32), states.astype(np.float32)


def _features(h: int, w: int) -> dict:
    scalar = {"shape": [1], "names": None}
    return {
        RGB_KEY: {"dtype": "image", "shape": [h, w, 3], "names": ["height", "width", "channels"]},
        DEPTH_KEY: {"dtype": "image", "shape": [h, w, 1], "names": ["height", "width", "channels"]},
        "observation.state": {"dtype": "float32", "shape": [7], "names": JOINT_NAMES},
        "action": {"dtype": "float32", "shape": [7], "names": JOINT_NAMES},
        "timestamp": {"dtype": "float32", **scalar},
        "frame_index": {"dtype": "int64", **scalar},
        "episode_index": {"dtype": "int64", **scalar},
        "index": {"dtype": "int64", **scalar},
        "task_index": {"dtype": "int64", **scalar},
    }


def _stats(values: np.ndarray) -> dict:
    return {"min": values.min(0).tolist(), "max": values.max(0).tolist(), "mean": values.mean(0).tolist(),
            "std": values.std(0).tolist(), "count": [int(len(values))]}


def _tasks_table(tasks: list[str]):
    """tasks.parquet as pandas writes a frame indexed by ``task`` (LeRobot reads it with ``pd.read_parquet``)."""
    import pyarrow as pa

    table = pa.table({"task_index": pa.array(range(len(tasks)), pa.int64()), "task": pa.array(tasks, pa.string())})
    pandas_meta = {"index_columns": ["task"], "column_indexes": [], "columns": [
        {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64",
         "metadata": None},
        {"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object", "metadata": None}],
        "creator": {"library": "pyarrow", "version": pa.__version__}, "pandas_version": "2.2.3"}
    return table.replace_schema_metadata({b"pandas": json.dumps(pandas_meta).encode()})


def write_lerobot(out: Path, samples: list[TrialSample], skipped: list[tuple[str, str]]) -> list[TrialSample]:
    """Write ``samples`` under ``out``; returns those written (a trial that never moved has no trajectory and is
    skipped with a warning naming it)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from trials.export import SkippedTrial

    kept = []
    for sample in samples:
        if len(sample.trial.joint_times) < 2:
            why = "it has no joint trajectory (the arm never moved), which a LeRobot episode needs"
            skipped.append((sample.row["id"], why))
            warnings.warn(f"trial {sample.row['id']} skipped: {why}", SkippedTrial, stacklevel=2)
            continue
        kept.append(sample)
    if not kept:
        raise OgrgError("none of the labelled trials has a joint trajectory to write as a LeRobot episode")
    h, w = kept[0].trial.frame.depth.shape
    tasks: list[str] = []
    columns: dict[str, list] = {k: [] for k in _features(h, w)}
    episodes: dict[str, list] = {k: [] for k in (
        "episode_index", "tasks", "length", "data/chunk_index", "data/file_index", "dataset_from_index",
        "dataset_to_index", "meta/episodes/chunk_index", "meta/episodes/file_index", "ogrg/trial_id",
        "ogrg/grasp", "ogrg/grasp_success", "ogrg/grounding_correct", "ogrg/corrected")}
    states_all, actions_all = [], []
    for episode, sample in enumerate(kept):
        trial = sample.trial
        if trial.frame.depth.shape != (h, w):
            raise OgrgError(f"trial {sample.row['id']}'s frame is {trial.frame.depth.shape[1]}x"
                            f"{trial.frame.depth.shape[0]}, others {w}x{h}: export trials of one camera together "
                            "(--rig)")
        if trial.instruction not in tasks:
            tasks.append(trial.instruction)
        times, states = _trajectory(sample)
        actions = np.concatenate([states[1:], states[-1:]])  # the next state: where the arm was sent
        rgb = {"bytes": _png(np.ascontiguousarray(trial.frame.rgb[:, :, ::-1])), "path": None}
        depth_mm = np.nan_to_num(trial.frame.depth * 1000.0, nan=0.0).clip(0, 65535).astype(np.uint16)
        depth = {"bytes": _png(depth_mm), "path": None}
        start, n = len(columns["index"]), len(times)
        columns[RGB_KEY] += [rgb] * n
        columns[DEPTH_KEY] += [depth] * n
        columns["observation.state"] += list(states)
        columns["action"] += list(actions)
        columns["timestamp"] += times.tolist()
        columns["frame_index"] += list(range(n))
        columns["episode_index"] += [episode] * n
        columns["index"] += list(range(start, start + n))
        columns["task_index"] += [tasks.index(trial.instruction)] * n
        states_all.append(states)
        actions_all.append(actions)
        g = trial.grasp
        for key, value in (("episode_index", episode), ("tasks", [trial.instruction]), ("length", n),
                           ("data/chunk_index", 0), ("data/file_index", 0), ("dataset_from_index", start),
                           ("dataset_to_index", start + n), ("meta/episodes/chunk_index", 0),
                           ("meta/episodes/file_index", 0), ("ogrg/trial_id", sample.row["id"]),
                           ("ogrg/grasp", None if g is None else [g.u, g.v, g.angle, g.width, g.depth]),
                           ("ogrg/grasp_success", sample.row.get("grasp_success")),
                           ("ogrg/grounding_correct", sample.row.get("grounding_correct")),
                           ("ogrg/corrected", sample.correction is not None)):
            episodes[key].append(value)
    image = pa.struct([("bytes", pa.binary()), ("path", pa.string())])
    vector = pa.list_(pa.float32(), 7)
    data = pa.table({
        RGB_KEY: pa.array(columns[RGB_KEY], image), DEPTH_KEY: pa.array(columns[DEPTH_KEY], image),
        "observation.state": pa.array([s.tolist() for s in columns["observation.state"]], vector),
        "action": pa.array([a.tolist() for a in columns["action"]], vector),
        "timestamp": pa.array(columns["timestamp"], pa.float32()),
        **{k: pa.array(columns[k], pa.int64()) for k in ("frame_index", "episode_index", "index", "task_index")},
    })
    for relative, table in ((DATA_PATH, data), (EPISODES_PATH, pa.table(episodes))):
        path = out / relative.format(chunk_index=0, file_index=0)
        path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(table, path)
    pq.write_table(_tasks_table(tasks), out / "meta" / "tasks.parquet")
    total = len(columns["index"])
    info = {
        "codebase_version": CODEBASE_VERSION, "robot_type": "panda", "total_episodes": len(kept),
        "total_frames": total, "total_tasks": len(tasks), "chunks_size": CHUNKS_SIZE,
        "data_files_size_in_mb": 100, "video_files_size_in_mb": 200, "fps": FPS,
        "splits": {"train": f"0:{len(kept)}"}, "data_path": DATA_PATH, "video_path": None,
        "features": _features(h, w),
    }
    (out / "meta" / "info.json").write_text(json.dumps(info, indent=2))
    stats = {"observation.state": _stats(np.concatenate(states_all)), "action": _stats(np.concatenate(actions_all))}
    (out / "meta" / "stats.json").write_text(json.dumps(stats, indent=2))
    return kept
