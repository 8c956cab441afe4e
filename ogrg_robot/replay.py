"""Reading trial recordings back: summaries, the viewer, and re-running a model on them.

Recordings are read with rerun's own reader (``rerun.chunk.RrdReader``); the entity paths
are those documented in ``ogrg_robot.record``. A recording whose writer died without closing
it (no footer) still reads; ``ensure_footer`` rewrites it into a complete file.

A recording from another rerun release is refused with the command that migrates it: the .rrd header names
the rerun version that wrote it, and rerun's encoding and component names change between minor releases, so
reading it as it is would fail far from the cause (a missing camera frame, an empty summary).
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import warnings
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ogrg_robot import record as R
from ogrg_robot.errors import OgrgError
from ogrg_robot.hardware import CameraIntrinsics, RGBDFrame
from ogrg_robot.perception import GraspPredictor, Grounder, PixelGrasp

# A re-run changes the target when its mask overlaps the recorded one less than this (IoU),
# and the grasp when its centre moves more than this many pixels or it turns more than this.
TARGET_IOU_THRESHOLD = 0.5
GRASP_DISTANCE_PX = 10.0
GRASP_ANGLE_DEG = 15.0

_U8, _F32, _F64 = 6, 34, 35  # rerun ChannelDatatype codes this module decodes
_DTYPES = {6: np.uint8, 7: np.int8, 8: np.uint16, 9: np.int16, 10: np.uint32, 11: np.int32,
           12: np.uint64, 13: np.int64, 33: np.float16, 34: np.float32, 35: np.float64}
_CHANNELS = {1: 1, 2: 3, 3: 4, 4: 3, 5: 4}  # ColorModel -> channels
_RRD_MAGIC = b"RRF"  # an .rrd starts with the FourCC "RRF<n>", then the writer's version: major, minor, patch, meta


def rrd_writer_version(path: str | Path) -> tuple[int, int, int]:
    """The rerun version (major, minor, patch) that wrote the .rrd at ``path``, read from its header."""
    path = Path(path)
    with path.open("rb") as f:
        head = f.read(8)
    if len(head) < 8 or not head.startswith(_RRD_MAGIC):
        raise OgrgError(f"{path} is not a rerun recording (.rrd): it lacks rerun's file header; give a file that "
                        f"`ogrg trial` wrote, or a trial id")
    return head[4], head[5], head[6]


def installed_rerun_version() -> tuple[int, int, int]:
    import rerun

    match = re.match(r"(\d+)\.(\d+)\.(\d+)", rerun.__version__)
    if match is None:
        raise OgrgError(f"cannot read the installed rerun version {rerun.__version__!r}: reinstall rerun-sdk")
    major, minor, patch = (int(x) for x in match.groups())
    return major, minor, patch


def check_rerun_version(path: str | Path) -> None:
    """Refuse, in one line that says how to migrate it, a recording from another rerun minor release (patch
    releases read each other's files)."""
    written, installed = rrd_writer_version(path), installed_rerun_version()
    if written[:2] == installed[:2]:
        return
    w, i = ".".join(map(str, written)), ".".join(map(str, installed))
    if written[:2] < installed[:2]:
        raise OgrgError(f"{path} was written by rerun {w} and this is rerun {i}: migrate it with "
                        f"`rerun rrd migrate {path}` (the old file is kept as .backup.rrd), then replay it again")
    raise OgrgError(f"{path} was written by rerun {w}, newer than the installed {i}: `rerun rrd migrate` only "
                    f"upgrades, so replay it with an ogrg-robot on rerun {w}")


class RecordingFile:
    """The chunks of one .rrd, by entity; columns are decoded only when asked for."""

    def __init__(self, path: str | Path):
        from rerun.chunk import RrdReader

        self.path = Path(path)
        if not self.path.is_file():
            raise OgrgError(f"recording {self.path} does not exist: check the path or the ledger's recording_path")
        check_rerun_version(self.path)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "no footer" warning: handled via ``complete``
            try:
                reader = RrdReader(self.path)
                recordings = reader.recordings()
                chunks = list(reader.stream()) if recordings else []
            except Exception as exc:
                raise OgrgError(f"{self.path} is not a readable rerun recording ({exc})") from exc
            try:
                reader.store()
                self.complete = True
            except Exception:
                self.complete = False
        if not recordings:
            raise OgrgError(f"{self.path} holds no recording: was it written by `ogrg trial`?")
        self.recording_id = recordings[0].recording_id
        self.application_id = recordings[0].application_id
        self._batches: dict[str, list] = {}
        for chunk in chunks:
            self._batches.setdefault(chunk.entity_path, []).append((chunk.is_static, chunk.to_record_batch()))
        self.metadata: dict = _json(self.text(R.METADATA)) or {}
        # None: written before the versions were stored (schema 1's layout, rerun from the file header).
        self.schema: int | None = self.metadata.get("recording_schema")
        self.rerun_version: str | None = self.metadata.get("rerun_version")
        if self.schema is not None and self.schema > R.RECORDING_SCHEMA:
            raise OgrgError(f"{self.path} has recording schema {self.schema}, newer than this ogrg-robot reads "
                            f"({R.RECORDING_SCHEMA}): replay it with the ogrg-robot that wrote it, or upgrade")

    @property
    def entities(self) -> list[str]:
        return sorted(self._batches)

    def has(self, entity: str) -> bool:
        return _abs(entity) in self._batches

    def column(self, entity: str, component: str) -> list[tuple[float | None, Any]]:
        """(time in s or None for static, arrow value) rows of ``Archetype:field``, sorted by time."""
        import pyarrow as pa

        rows: list[tuple[float | None, Any]] = []
        for is_static, batch in self._batches.get(_abs(entity), []):
            if component not in batch.schema.names:
                continue
            values = batch.column(component)
            if is_static or R.TIMELINE not in batch.schema.names:
                times = [None] * len(values)
            else:
                times = (batch.column(R.TIMELINE).cast(pa.int64()).to_numpy(zero_copy_only=False) / 1e9).tolist()
            rows.extend((t, values[i]) for i, t in enumerate(times) if values[i].is_valid)
        rows.sort(key=lambda row: -np.inf if row[0] is None else row[0])
        return rows

    def components(self, entity: str) -> set[str]:
        """The ``Archetype:field`` columns logged on ``entity``."""
        return {name for _, batch in self._batches.get(_abs(entity), []) for name in batch.schema.names if ":" in name}

    def timeline(self, entity: str) -> list[float]:
        """The entity's times on the trial timeline (s) in the order they were written, static rows left out."""
        import pyarrow as pa

        return [t for is_static, batch in self._batches.get(_abs(entity), [])
                if not is_static and R.TIMELINE in batch.schema.names
                for t in (batch.column(R.TIMELINE).cast(pa.int64()).to_numpy(zero_copy_only=False) / 1e9).tolist()]

    def first_written(self, entity: str, component: str) -> list[Any]:
        """The values of ``Archetype:field`` in the order they were written (``column`` sorts them by time)."""
        return [batch.column(component)[i] for _, batch in self._batches.get(_abs(entity), [])
                if component in batch.schema.names for i in range(len(batch)) if batch.column(component)[i].is_valid]

    def first(self, entity: str, component: str) -> tuple[float | None, Any] | None:
        rows = self.column(entity, component)
        return rows[0] if rows else None

    def last(self, entity: str, component: str) -> tuple[float | None, Any] | None:
        rows = self.column(entity, component)
        return rows[-1] if rows else None

    def times(self) -> list[float]:
        """Every time stamp on the trial timeline."""
        import pyarrow as pa

        out: list[float] = []
        for batches in self._batches.values():
            for is_static, batch in batches:
                if not is_static and R.TIMELINE in batch.schema.names:
                    out.extend((batch.column(R.TIMELINE).cast(pa.int64()).to_numpy(zero_copy_only=False) / 1e9).tolist())
        return out

    def text(self, entity: str, component: str = "TextDocument:text", which: str = "last") -> str | None:
        row = self.last(entity, component) if which == "last" else self.first(entity, component)
        return None if row is None else str(row[1].as_py()[0])

    def image(self, entity: str, archetype: str = "Image", which: str = "first") -> np.ndarray | None:
        pick = self.first if which == "first" else self.last
        buffer, fmt = pick(entity, f"{archetype}:buffer"), pick(entity, f"{archetype}:format")
        if buffer is None or fmt is None:
            return None
        return _decode_image(buffer[1], fmt[1].as_py()[0])


def _abs(entity: str) -> str:
    return entity if entity.startswith("/") else "/" + entity


def _decode_image(buffer_value, fmt: dict) -> np.ndarray:
    dtype = _DTYPES.get(fmt.get("channel_datatype", -1))
    if dtype is None:
        raise OgrgError(f"image format {fmt} is not one replay can decode (raw pixel images only)")
    raw = buffer_value.values.flatten().to_numpy(zero_copy_only=False).tobytes()
    pixels = np.frombuffer(raw, dtype=dtype)
    h, w = int(fmt["height"]), int(fmt["width"])
    channels = _CHANNELS.get(fmt.get("color_model", 0), 1)
    return pixels.reshape((h, w, channels) if channels > 1 else (h, w)).copy()


def _col_major(values, n: int) -> np.ndarray:
    """A rerun matrix (stored column-major) as a row-major numpy array."""
    return np.asarray(values, dtype=float).reshape(n, n).T


# -- summaries --------------------------------------------------------------------------


@dataclass
class ReplaySummary:
    path: Path
    trial_id: str
    entities: list[str]
    duration_s: float
    phases: dict[str, float]  # phase -> seconds, in the order they first ran (repeats summed)
    verdict: dict | None
    instruction: str | None
    instruction_kind: str | None
    metadata: dict = field(default_factory=dict)
    complete: bool = True  # False: the writer died before closing the file (no footer)
    written_by: str | None = None  # "rerun 0.41.0, recording schema 1" (None: a recording without them)

    def format(self) -> str:
        lines = [f"trial {self.trial_id}  ({self.path})"]
        if self.written_by:
            lines.append(f"  written by: {self.written_by}")
        if not self.complete:
            lines.append("  recording was not closed (writer died); run `ogrg replay ... --repair` to add a footer")
        for key in ("rig", "method", "checkpoint_hash", "operator", "scene_id"):
            if self.metadata.get(key) is not None:
                lines.append(f"  {key}: {self.metadata[key]}")
        kind = f" [{self.instruction_kind}]" if self.instruction_kind else ""
        lines.append(f"  instruction: {self.instruction!r}{kind}" if self.instruction else "  instruction: (none)")
        lines.append(f"  duration: {self.duration_s:.2f} s, {len(self.entities)} entities")
        if self.phases:
            lines.append("  phases: " + ", ".join(f"{k} {v:.2f} s" for k, v in self.phases.items()))
        lines.append(f"  verdict: {R.to_json(self.verdict) if self.verdict is not None else '(none: trial did not finish)'}")
        return "\n".join(lines)


def _instruction(recording: RecordingFile) -> tuple[str | None, str | None]:
    text = recording.text(R.INSTRUCTION, which="first")
    if text is None:
        return None, None
    body, sep, kind = text.rpartition("\n\nkind: ")
    return (body, kind) if sep else (text, None)


def _json(text: str | None) -> Any:
    import json

    return None if text is None else json.loads(text)


def summarize(path: str | Path) -> ReplaySummary:
    """Entities, duration, phases, verdict and instruction of one recording, without a display."""
    recording = RecordingFile(path)
    times = recording.times()
    phases: list[tuple[float, str, float]] = []
    prefix = _abs(R.PHASE_DURATIONS) + "/"
    for entity in recording.entities:
        if entity.startswith(prefix):
            for t, value in recording.column(entity, "Scalars:scalars"):
                phases.append((t or 0.0, entity[len(prefix):], float(value.as_py()[0])))
    # The order they ran in: the phase log's lines, in the order written (phases that take no simulated time
    # share one time stamp, so times alone cannot order them).
    ran = [str(v.as_py()[0]).rpartition(": ")[0] for v in recording.first_written(R.PHASES, "TextLog:text")]
    rank = {name: i for i, name in reversed(list(enumerate(ran)))}
    phases.sort(key=lambda row: (row[0], rank.get(row[1], len(rank))))
    totals: dict[str, float] = {}
    for _, name, duration in phases:
        totals[name] = totals.get(name, 0.0) + duration
    instruction, kind = _instruction(recording)
    return ReplaySummary(
        path=recording.path,
        trial_id=recording.recording_id,
        entities=recording.entities,
        duration_s=(max(times) - min(times)) if times else 0.0,
        phases=totals,
        verdict=_json(recording.text(R.VERDICT)),
        instruction=instruction,
        instruction_kind=kind,
        metadata=recording.metadata,
        complete=recording.complete,
        written_by=_written_by(recording),
    )


def _written_by(recording: RecordingFile) -> str | None:
    if recording.rerun_version is None and recording.schema is None:
        return None
    return f"rerun {recording.rerun_version or '?'}, recording schema {recording.schema or '?'}"


def ensure_footer(path: str | Path) -> bool:
    """Rewrite a recording that was never closed into a complete one; True if it was rewritten.

    The default viewer layout (a separate blueprint store) is not carried over.
    """
    from rerun.chunk import RrdReader

    recording = RecordingFile(path)
    if recording.complete:
        return False
    tmp = recording.path.with_suffix(".repair.rrd")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        RrdReader(recording.path).stream().write_rrd(
            tmp, application_id=recording.application_id, recording_id=recording.recording_id
        )
    tmp.replace(recording.path)
    return True


def rerun_executable() -> str:
    exe = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    if not Path(exe).exists():
        raise OgrgError("the rerun viewer is not installed: `pip install rerun-sdk==0.41.0` puts `rerun` on PATH")
    return exe


def open_viewer(path: str | Path) -> subprocess.Popen:
    """Open the recording in the rerun viewer (a separate process that outlives this one)."""
    path = Path(path)
    if not path.is_file():
        raise OgrgError(f"recording {path} does not exist")
    check_rerun_version(path)
    return subprocess.Popen([rerun_executable(), str(path)], start_new_session=True)


def recording_file(ref: str | Path) -> Path | None:
    """``ref`` as a recording file when it names one (a .rrd or an existing path), else None (a trial id, which
    the command looks up in its ledger)."""
    candidate = Path(ref)
    if candidate.suffix == ".rrd" or candidate.exists():
        if not candidate.is_file():
            raise OgrgError(f"recording {candidate} does not exist")
        return candidate
    return None


# -- re-running a model on recorded inputs ------------------------------------------------


def load_trial_inputs(path: str | Path) -> tuple[RGBDFrame, str, np.ndarray | None, PixelGrasp | None]:
    """The first recorded frame, the instruction, the recorded target mask and grasp (``recorded_inputs``)."""
    inputs = recorded_inputs(RecordingFile(path))
    return inputs.frame, inputs.instruction, inputs.mask, inputs.grasp


@dataclass
class RecordedInputs:
    """What a trial's models were given and answered, as its recording holds them."""

    frame: RGBDFrame
    instruction: str
    kind: str | None
    mask: np.ndarray | None
    grasp: PixelGrasp | None


def recorded_inputs(recording: RecordingFile) -> RecordedInputs:
    """The first recorded frame, the instruction and its kind, the recorded target mask and grasp.

    The frame's ``timestamp`` is its time on the trial timeline (s); intrinsics and pose
    come back at float32 precision. Mask and grasp are None when the trial stopped before them.
    """
    rgb = recording.image(R.RGB, "Image")
    depth = recording.image(R.DEPTH, "DepthImage")
    pinhole = recording.first(R.IMAGE, "Pinhole:image_from_camera")
    resolution = recording.first(R.IMAGE, "Pinhole:resolution")
    if rgb is None or depth is None or pinhole is None:
        raise OgrgError(f"{recording.path} has no camera frame: the trial stopped before perception")
    K = _col_major(pinhole[1].as_py()[0], 3)
    w, h = resolution[1].as_py()[0] if resolution is not None else (rgb.shape[1], rgb.shape[0])
    intrinsics = CameraIntrinsics(float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]), int(w), int(h))
    T = np.eye(4)
    translation = recording.first(R.CAMERA, "Transform3D:translation")
    rotation = recording.first(R.CAMERA, "Transform3D:mat3x3")
    if translation is not None:
        T[:3, 3] = translation[1].as_py()[0]
    if rotation is not None:
        T[:3, :3] = _col_major(rotation[1].as_py()[0], 3)
    frame = RGBDFrame(
        rgb=rgb.astype(np.uint8), depth=depth.astype(np.float32), intrinsics=intrinsics,
        T_base_camera=T, timestamp=float(pinhole[0] or 0.0),
    )
    instruction, kind = _instruction(recording)
    mask_image = recording.image(R.TARGET_MASK, "SegmentationImage")
    mask = None if mask_image is None else mask_image.astype(bool)
    params = _json(recording.text(R.GRASP_PARAMS, which="first"))
    grasp = None
    if params is not None:
        grasp = PixelGrasp(params["u"], params["v"], params["angle"], params["width"], params["depth"],
                           params.get("quality", 1.0))
    return RecordedInputs(frame, instruction or "", kind, mask, grasp)


def mask_iou(a: np.ndarray | None, b: np.ndarray | None) -> float:
    """IoU of two boolean masks; two empty (or missing) masks agree fully."""
    a = np.zeros((0,), bool) if a is None else np.asarray(a, bool)
    b = np.zeros((0,), bool) if b is None else np.asarray(b, bool)
    if a.size == 0 or b.size == 0:
        return 1.0 if not a.any() and not b.any() else 0.0
    if a.shape != b.shape:
        raise ValueError(f"masks differ in shape: {a.shape} vs {b.shape}")
    union = np.logical_or(a, b).sum()
    return 1.0 if union == 0 else float(np.logical_and(a, b).sum() / union)


def grasp_angle_change_deg(a: float, b: float) -> float:
    """Angle between two planar grasps in degrees, in [0, 90]: a half turn is the same grasp."""
    d = (a - b + np.pi / 2) % np.pi - np.pi / 2
    return float(abs(np.degrees(d)))


@runtime_checkable
class _TableAware(Protocol):
    """A grasp predictor whose hand-collision check ignores a table at ``table_z`` (the MGN, the geometric one)."""

    table_z: float


def compare_with(paths: Iterable[str | Path], grounder: Grounder, predictor: GraspPredictor | None) -> list[dict]:
    """Ground and predict again on each recording's frame; report whether target and grasp change.

    Per trial: ``mask_iou`` with the recorded mask, ``target_changed`` (IoU < 0.5),
    ``grasp_distance_px`` and ``grasp_angle_change_deg`` against the recorded grasp, and
    ``grasp_changed`` (> 10 px or > 15 deg; also when only one of the two has a grasp).
    A recording that cannot be replayed gets an ``error`` entry instead. ``predictor`` None: the grasp
    comes from the grounder's RGS maps, as in the loop. A predictor with a ``table_z`` (its collision
    check ignores the table) gets the recorded rig's, as in the trial.
    """
    from ogrg_robot.grasp.codec import pixel_grasp_from_maps

    results = []
    table_aware = predictor if isinstance(predictor, _TableAware) else None
    default_table_z = table_aware.table_z if table_aware is not None else 0.0
    for path in paths:
        row: dict[str, Any] = {"path": str(path)}
        try:
            recording = RecordingFile(path)
            recording_id = recording.recording_id
            frame, instruction, old_mask, old_grasp = load_trial_inputs(path)
        except OgrgError as exc:
            row.update(trial_id=Path(path).stem, error=str(exc))
            results.append(row)
            continue
        if table_aware is not None:
            table_z = (_json(recording.text(R.METADATA)) or {}).get("table_z")
            table_aware.table_z = default_table_z if table_z is None else float(table_z)
        grounding = grounder.ground(frame, instruction)
        new_grasp = None
        if not grounding.empty:
            new_grasp = (predictor.predict(frame, grounding) if predictor is not None
                         else pixel_grasp_from_maps(grounding, frame))
        iou = mask_iou(old_mask, grounding.mask)
        row.update(
            trial_id=recording_id,
            instruction=instruction,
            grounder=grounder.name,
            predictor=predictor.name if predictor is not None else "rgs-maps",
            mask_iou=iou,
            target_changed=bool(iou < TARGET_IOU_THRESHOLD),
            had_recorded_mask=old_mask is not None,
        )
        if old_grasp is not None and new_grasp is not None:
            distance = float(np.hypot(new_grasp.u - old_grasp.u, new_grasp.v - old_grasp.v))
            angle = grasp_angle_change_deg(new_grasp.angle, old_grasp.angle)
            row.update(grasp_distance_px=distance, grasp_angle_change_deg=angle,
                       grasp_changed=bool(distance > GRASP_DISTANCE_PX or angle > GRASP_ANGLE_DEG))
        else:
            row.update(grasp_distance_px=None, grasp_angle_change_deg=None,
                       grasp_changed=(old_grasp is None) != (new_grasp is None))
        # The verdict a trial would get changes with either: another object, or another grasp on it.
        row["verdict_changed"] = bool(row["target_changed"] or row["grasp_changed"])
        if new_grasp is not None:
            row["new_grasp"] = {"u": new_grasp.u, "v": new_grasp.v, "angle": new_grasp.angle, "width": new_grasp.width}
        results.append(row)
    if table_aware is not None:
        table_aware.table_z = default_table_z
    return results


def format_comparison(rows: list[dict]) -> str:
    """A short table: one line per trial, then how many changed."""
    lines = [f"{'trial':<28} {'IoU':>5} {'target':>8} {'dist px':>8} {'angle':>6} {'grasp':>8}"]
    for row in rows:
        if "error" in row:
            lines.append(f"{row['trial_id']:<28} error: {row['error']}")
            continue
        dist = "-" if row["grasp_distance_px"] is None else f"{row['grasp_distance_px']:.1f}"
        angle = "-" if row["grasp_angle_change_deg"] is None else f"{row['grasp_angle_change_deg']:.0f}"
        lines.append(
            f"{row['trial_id']:<28} {row['mask_iou']:>5.2f} {'CHANGED' if row['target_changed'] else 'same':>8} "
            f"{dist:>8} {angle:>6} {'CHANGED' if row['grasp_changed'] else 'same':>8}"
        )
    ok = [r for r in rows if "error" not in r]
    lines.append(
        f"{sum(r['target_changed'] for r in ok)}/{len(ok)} targets and "
        f"{sum(r['grasp_changed'] for r in ok)}/{len(ok)} grasps changed"
    )
    lines.append(f"{sum(r['verdict_changed'] for r in ok)}/{len(ok)} verdicts would change (a new target or grasp)")
    return "\n".join(lines)


def run_replay_command(
    paths: list[Path],
    *,
    headless: bool = False,
    grounder: Grounder | None = None,
    predictor: GraspPredictor | None = None,
    repair: bool = False,
    as_json: bool = False,
    echo: Callable[[str], Any] = print,
) -> int:
    """What `ogrg replay` does with the recordings at ``paths``; returns the exit code.

    With a grounder (built from ``--checkpoint``) the models run again on each recording and the changes are
    reported (``predictor`` None: the grasp from the grounder's RGS maps); with ``headless`` a summary is
    printed; otherwise the viewer opens. ``repair`` first completes recordings whose writer died.
    """
    import json

    if not paths:
        raise OgrgError("give at least one TRIAL_ID or FILE.rrd to replay")
    if repair:
        for path in paths:
            if ensure_footer(path):
                echo(f"repaired {path}")
    if grounder is not None:
        rows = compare_with(paths, grounder, predictor)
        echo(json.dumps(rows, indent=2, default=R._json_default) if as_json else format_comparison(rows))
        return 1 if any("error" in r for r in rows) else 0
    if headless or as_json:
        summaries = [summarize(path) for path in paths]
        if as_json:
            echo(json.dumps([{**s.__dict__, "path": str(s.path)} for s in summaries], indent=2,
                            default=R._json_default))
        else:
            echo("\n\n".join(s.format() for s in summaries))
        return 0
    for path in paths:
        open_viewer(path)
        echo(f"opened {path} in the rerun viewer")
    return 0


# -- the stored layout ------------------------------------------------------------------


@dataclass(frozen=True)
class LayoutView:
    """One view of a stored layout: its kind (``TextDocument``, ``Spatial3D``, ...), name, origin and query."""

    kind: str
    name: str
    origin: str
    query: tuple[str, ...]

    def includes(self, entity: str) -> bool:
        """Whether the view's query takes in ``entity`` (an exclusion wins over an inclusion)."""
        included = False
        for rule in self.query:
            for line in rule.splitlines():
                line = line.strip()
                if not line:
                    continue
                sign, _, path = line.partition(" ") if line[0] in "+-" else ("+", " ", line)
                if _matches(path.replace("$origin", self.origin.rstrip("/") or ""), entity):
                    if sign == "-":
                        return False
                    included = True
        return included


def _matches(pattern: str, entity: str) -> bool:
    pattern, entity = _abs(pattern.strip()), _abs(entity)
    if pattern.endswith("/**"):
        root = pattern[: -len("/**")] or "/"
        return entity == root or entity.startswith(root.rstrip("/") + "/")
    return entity == pattern


def stored_layouts(path: str | Path) -> list[list[LayoutView]]:
    """The views of each layout (blueprint) stored in a recording, in the order they were written (the last is
    the default)."""
    import pyarrow as pa
    from rerun.chunk import RrdReader

    check_rerun_version(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reader = RrdReader(Path(path))
        layouts: list[tuple[float, list[LayoutView]]] = []
        for store in reader.blueprints():
            fields: dict[str, dict[str, Any]] = {}
            written = np.inf  # the store's first log time: the reader lists stores by id, not in order
            for chunk in reader.stream(store=store):
                batch = chunk.to_record_batch()
                entity = chunk.entity_path
                if "log_time" in batch.schema.names and len(batch):
                    written = min(written, float(batch.column("log_time").cast(pa.int64()).to_numpy().min()))
                for name in batch.schema.names:
                    if name.startswith(("ViewBlueprint:", "ViewContents:")):
                        values = [v for v in batch.column(name).to_pylist() if v]
                        if values:
                            view = entity.removesuffix("/ViewContents")
                            fields.setdefault(view, {})[name] = values[-1]
            layouts.append((written, [
                LayoutView(kind=f["ViewBlueprint:class_identifier"][0], name=(f.get("ViewBlueprint:display_name") or [""])[0],
                           origin=(f.get("ViewBlueprint:space_origin") or ["/"])[0],
                           query=tuple(f.get("ViewContents:query") or ["$origin/**"]))
                for f in fields.values() if "ViewBlueprint:class_identifier" in f
            ]))
    return [views for _, views in sorted(layouts, key=lambda layout: layout[0])]
