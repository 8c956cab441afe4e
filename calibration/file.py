"""The calibration file: where the camera is, how it was found, and for which rig.

TOML (the default, and what ``.toml`` paths get) or JSON (``.json``), written so that a
person can read it. Example::

    # ogrg hand-eye calibration: T_base_camera maps camera-frame points to the robot base frame.
    rig = "lab-panda"
    mode = "eye_to_hand"
    created = 2025-01-31T09:12:00Z
    method = "PARK"
    refined = true
    sample_count = 15
    T_base_camera = [
      [0.0, -1.0, 0.0, 0.55],
      ...
    ]

    [intrinsics]
    fx = 1477.2 ...

    [residuals]
    reprojection_px = 0.21 ...

Calibrations are kept, never overwritten: `ogrg calibrate` writes each one into the rig's
calibration folder under its date and camera serial (``2025-01-31T091200Z_123456789012.toml``),
and a rig file whose ``calibration`` names a folder uses the newest one in it made for that
rig (by its ``created`` time). A rig file may also pin one file; calibrating onto that file
moves the old one aside under its date first.
"""

from __future__ import annotations

import json
import math
import tomllib
import warnings
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable

import numpy as np

from calibration.board import BoardSpec
from ogrg_robot.errors import OgrgError
from ogrg_robot.hardware import CameraIntrinsics
from ogrg_robot.rig import CalibrationWarning, CameraCalibration, RigConfig

FORMAT_VERSION = 1
CALIBRATION_SUFFIXES = (".toml", ".json")

# What an eye-to-hand calibration with a rigid board plate and 15 poses of large tilts reaches; above any of these,
# find the cause (a board that flexes or slips, too little tilt, a moving camera stand) and recalibrate.
ACCEPTABLE_REPROJECTION_PX = 1.0  # RMS of the board corners predicted through the robot and the calibration
ACCEPTABLE_SPREAD_MM = 2.0  # RMS spread of the board in the gripper frame
ACCEPTABLE_SPREAD_DEG = 0.5
ACCEPTABLE_VERIFY_MM = 3.0  # mean error of the predicted board centre on fresh poses (`--verify`)
ACCEPTABLE_VERIFY_DEG = 0.5


@dataclass
class Residuals:
    reprojection_px: float  # RMS, board corners predicted through the robot pose and the calibration
    pnp_reprojection_px: float  # mean per-sample PnP fit
    spread_mm: float  # RMS spread of the board pose in the gripper frame, translation
    spread_deg: float  # and rotation
    dropped: int = 0  # outlier samples left out
    rejected: int = 0  # samples with no usable board detection

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in ("reprojection_px", "pnp_reprojection_px", "spread_mm", "spread_deg",
                                               "dropped", "rejected")}

    @classmethod
    def from_dict(cls, d: dict) -> "Residuals":
        return cls(
            reprojection_px=float(d["reprojection_px"]),
            pnp_reprojection_px=float(d.get("pnp_reprojection_px", math.nan)),
            spread_mm=float(d["spread_mm"]),
            spread_deg=float(d["spread_deg"]),
            dropped=int(d.get("dropped", 0)),
            rejected=int(d.get("rejected", 0)),
        )


@dataclass
class Calibration:
    """An eye-to-hand calibration (``T_base_camera``) or an eye-in-hand one (``T_gripper_camera``)."""

    rig: str
    T_base_camera: np.ndarray | None
    intrinsics: CameraIntrinsics | None
    board: BoardSpec
    method: str
    residuals: Residuals
    sample_count: int
    created: datetime = field(default_factory=lambda: datetime.now(timezone.utc))
    mode: str = "eye_to_hand"
    refined: bool = True
    T_gripper_board: np.ndarray | None = None  # eye-to-hand: where the board sits on the gripper
    T_gripper_camera: np.ndarray | None = None  # eye-in-hand only
    T_base_board: np.ndarray | None = None  # eye-in-hand only
    gripper_frame: str = ""  # the URDF frame the robot poses refer to, e.g. panda_grasptarget
    distortion: list[float] = field(default_factory=list)
    methods: list[dict] = field(default_factory=list)  # each method's consistency, for the record
    verify: dict | None = None  # `ogrg calibrate --verify` figures, when run
    camera_serial: str = ""  # the camera it was made with ("" when the driver reports none)
    path: Path | None = None  # the file it was read from

    def age_days(self, now: datetime | None = None) -> float:
        now = now or datetime.now(timezone.utc)
        return (now - self.created).total_seconds() / 86400.0

    def summary(self) -> str:
        r = self.residuals
        return (
            f"{self.mode} calibration of rig '{self.rig}' from {self.sample_count} samples ({self.method}"
            f"{' + refinement' if self.refined else ''}): reprojection {r.reprojection_px:.2f} px, "
            f"board spread {r.spread_mm:.2f} mm / {r.spread_deg:.3f} deg, made {self.created:%Y-%m-%d %H:%M} UTC"
            + (f" with camera {self.camera_serial}" if self.camera_serial else "")
        )

    def above_acceptable(self) -> list[str]:
        """The residuals (and verification errors) above what a good calibration reaches; empty when none is."""
        r, out = self.residuals, []
        if r.reprojection_px > ACCEPTABLE_REPROJECTION_PX:
            out.append(f"reprojection {r.reprojection_px:.2f} px > {ACCEPTABLE_REPROJECTION_PX:g} px")
        if r.spread_mm > ACCEPTABLE_SPREAD_MM:
            out.append(f"board spread {r.spread_mm:.2f} mm > {ACCEPTABLE_SPREAD_MM:g} mm")
        if r.spread_deg > ACCEPTABLE_SPREAD_DEG:
            out.append(f"board spread {r.spread_deg:.3f} deg > {ACCEPTABLE_SPREAD_DEG:g} deg")
        if self.verify:
            if float(self.verify["mean_mm"]) > ACCEPTABLE_VERIFY_MM:
                out.append(f"verify error {float(self.verify['mean_mm']):.2f} mm > {ACCEPTABLE_VERIFY_MM:g} mm")
            if float(self.verify["mean_deg"]) > ACCEPTABLE_VERIFY_DEG:
                out.append(f"verify error {float(self.verify['mean_deg']):.3f} deg > {ACCEPTABLE_VERIFY_DEG:g} deg")
        return out


# ----------------------------------------------------------------------------- to and from mappings


def _matrix(value: Any, name: str, where: str) -> np.ndarray:
    try:
        T = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise OgrgError(f"{where}: {name} must be a 4x4 matrix of numbers") from None
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise OgrgError(f"{where}: {name} must be a finite 4x4 matrix, got shape {T.shape}")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-5) or np.linalg.det(R) < 0 or not np.allclose(T[3], [0, 0, 0, 1]):
        raise OgrgError(f"{where}: {name} is not a rigid transform (rotation not orthonormal or last row not 0 0 0 1)")
    return T


def _rows(T: np.ndarray | None) -> list[list[float]] | None:
    return None if T is None else [[float(v) for v in row] for row in np.asarray(T)]


def to_dict(cal: Calibration) -> dict:
    d: dict[str, Any] = {
        "format": FORMAT_VERSION,
        "rig": cal.rig,
        "mode": cal.mode,
        "created": cal.created.astimezone(timezone.utc).replace(microsecond=0),
        "method": cal.method,
        "refined": cal.refined,
        "sample_count": cal.sample_count,
        "gripper_frame": cal.gripper_frame,
        "camera_serial": cal.camera_serial,
    }
    for name in ("T_base_camera", "T_gripper_board", "T_gripper_camera", "T_base_board"):
        if getattr(cal, name) is not None:
            d[name] = _rows(getattr(cal, name))
    if cal.intrinsics is not None:
        d["intrinsics"] = dict(cal.intrinsics.to_dict(), distortion=[float(v) for v in cal.distortion])
    d["board"] = cal.board.to_dict()
    d["residuals"] = cal.residuals.to_dict()
    if cal.verify:
        d["verify"] = dict(cal.verify)
    if cal.methods:
        d["methods"] = [dict(m) for m in cal.methods]
    return d


def from_dict(d: dict, where: str = "calibration") -> Calibration:
    try:
        mode = str(d.get("mode", "eye_to_hand"))
        created = d["created"]
        if isinstance(created, str):
            created = datetime.fromisoformat(created.replace("Z", "+00:00"))
        if created.tzinfo is None:
            created = created.replace(tzinfo=timezone.utc)
        intr = d.get("intrinsics")
        cal = Calibration(
            rig=str(d["rig"]),
            T_base_camera=_matrix(d["T_base_camera"], "T_base_camera", where) if "T_base_camera" in d else None,
            intrinsics=CameraIntrinsics.from_dict(intr) if intr else None,
            board=BoardSpec.from_dict(d["board"]),
            method=str(d["method"]),
            residuals=Residuals.from_dict(d["residuals"]),
            sample_count=int(d["sample_count"]),
            created=created,
            mode=mode,
            refined=bool(d.get("refined", False)),
            T_gripper_board=_matrix(d["T_gripper_board"], "T_gripper_board", where) if "T_gripper_board" in d else None,
            T_gripper_camera=_matrix(d["T_gripper_camera"], "T_gripper_camera", where) if "T_gripper_camera" in d else None,
            T_base_board=_matrix(d["T_base_board"], "T_base_board", where) if "T_base_board" in d else None,
            gripper_frame=str(d.get("gripper_frame", "")),
            distortion=[float(v) for v in (intr or {}).get("distortion", [])],
            methods=[dict(m) for m in d.get("methods", [])],
            verify=dict(d["verify"]) if "verify" in d else None,
            camera_serial=str(d.get("camera_serial", "")),
        )
    except KeyError as exc:
        raise OgrgError(f"{where} lacks the key {exc}; recalibrate with `ogrg calibrate`") from None
    except (TypeError, ValueError) as exc:
        raise OgrgError(f"{where} has a malformed entry ({exc}); recalibrate with `ogrg calibrate`") from None
    if mode == "eye_to_hand" and cal.T_base_camera is None:
        raise OgrgError(f"{where} is an eye-to-hand calibration without T_base_camera; recalibrate with `ogrg calibrate`")
    if mode == "eye_in_hand" and cal.T_gripper_camera is None:
        raise OgrgError(f"{where} is an eye-in-hand calibration without T_gripper_camera; recalibrate")
    if mode not in ("eye_to_hand", "eye_in_hand"):
        raise OgrgError(f"{where}: unknown mode '{mode}' (expected eye_to_hand or eye_in_hand)")
    return cal


# ----------------------------------------------------------------------------- TOML writing

HEADER = (
    "# ogrg hand-eye calibration, written by `ogrg calibrate`.\n"
    "# T_base_camera maps camera-frame points (OpenCV: x right, y down, z forward) to the robot\n"
    "# base frame; metres. Residuals: reprojection in pixels, board spread in mm and degrees.\n"
)


def _toml_value(v: Any, indent: str = "") -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # a JSON string is a valid TOML basic string
    if isinstance(v, datetime):
        return v.astimezone(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    if isinstance(v, (list, tuple)):
        if v and all(isinstance(x, (list, tuple)) for x in v):
            inner = ",\n".join(f"{indent}  {_toml_value(x)}" for x in v)
            return f"[\n{inner},\n{indent}]"
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def dumps_toml(d: dict) -> str:
    lines = [HEADER]
    scalars = {k: v for k, v in d.items() if not isinstance(v, dict) and not _is_table_list(v)}
    for k, v in scalars.items():
        lines.append(f"{k} = {_toml_value(v)}")
    for k, v in d.items():
        if isinstance(v, dict):
            lines.append(f"\n[{k}]")
            lines.extend(f"{kk} = {_toml_value(vv)}" for kk, vv in v.items() if vv is not None)
    for k, v in d.items():
        if _is_table_list(v):
            for item in v:
                lines.append(f"\n[[{k}]]")
                lines.extend(f"{kk} = {_toml_value(vv)}" for kk, vv in item.items() if vv is not None)
    return "\n".join(lines) + "\n"


def _is_table_list(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


# ----------------------------------------------------------------------------- files


def save_calibration(cal: Calibration, path: str | Path) -> Path:
    """Write ``cal`` as TOML (JSON when ``path`` ends in .json); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    d = to_dict(cal)
    if path.suffix.lower() == ".json":
        d["created"] = d["created"].strftime("%Y-%m-%dT%H:%M:%SZ")
        text = json.dumps(d, indent=2) + "\n"
    else:
        text = dumps_toml(d)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)  # never leave a half-written calibration behind
    return path


def load_calibration(path: str | Path) -> Calibration:
    path = Path(path)
    if not path.is_file():
        raise OgrgError(f"calibration file {path} does not exist; run `ogrg calibrate --rig RIG --out {path}`")
    text = path.read_text()
    try:
        d = json.loads(text) if path.suffix.lower() == ".json" else tomllib.loads(text)
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
        raise OgrgError(f"calibration file {path} cannot be parsed: {exc}") from None
    cal = from_dict(d, where=f"calibration file {path}")
    cal.path = path
    return cal


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name) or "rig"


def default_calibration_path(rig_name: str, root: Path | None = None) -> Path:
    """``<data dir>/calibrations/<rig>/``: the folder `ogrg calibrate` writes into unless told otherwise."""
    from ogrg_robot.paths import calibrations_dir, data_dir

    return calibrations_dir(root or data_dir()) / _safe(rig_name)


def is_calibration_folder(path: Path) -> bool:
    """A rig file's ``calibration`` names a folder of dated calibrations unless it names a .toml or .json file."""
    return path.is_dir() or path.suffix.lower() not in CALIBRATION_SUFFIXES


def dated_name(cal: Calibration) -> str:
    """``2025-01-31T091200Z_<camera serial>.toml``: sorts by date, says which camera."""
    return f"{cal.created.astimezone(timezone.utc):%Y-%m-%dT%H%M%SZ}_{_safe(cal.camera_serial or 'camera')}.toml"


def keep_calibration(cal: Calibration, target: str | Path) -> Path:
    """Write ``cal`` without losing an earlier one: into the folder ``target`` under its date and camera serial,
    or onto the file ``target`` after moving the file there aside under that file's own date."""
    target = Path(target)
    if is_calibration_folder(target):
        path = target / dated_name(cal)
        if path.exists():  # two calibrations within one second: keep both
            path = path.with_name(f"{path.stem}-{datetime.now(timezone.utc):%f}{path.suffix}")
        return save_calibration(cal, path)
    if target.exists():
        try:
            created = load_calibration(target).created
        except OgrgError:  # unreadable: its file time still dates it
            created = datetime.fromtimestamp(target.stat().st_mtime, timezone.utc)
        target.replace(target.with_name(f"{target.stem}.{created:%Y-%m-%dT%H%M%SZ}{target.suffix}"))
    return save_calibration(cal, target)


def newest_calibration(folder: Path, rig_name: str) -> Calibration | None:
    """The newest calibration in ``folder`` made for ``rig_name`` (by its ``created`` time), or None."""
    if not folder.is_dir():
        return None
    found = [load_calibration(p) for p in sorted(folder.iterdir())
             if p.is_file() and p.suffix.lower() in CALIBRATION_SUFFIXES]
    mine = [c for c in found if c.rig == rig_name]
    return max(mine, key=lambda c: c.created) if mine else None


# ----------------------------------------------------------------------------- use by a rig


def calibration_warnings(cal: Calibration, config: RigConfig, now: datetime | None = None) -> list[str]:
    """What is doubtful about using ``cal`` on the rig ``config`` (empty when nothing is)."""
    out = []
    age = cal.age_days(now)
    if age > config.calibration_max_age_days:
        out.append(
            f"calibration {cal.path or ''} is {age:.0f} days old (limit {config.calibration_max_age_days:g} days): "
            f"recalibrate with `ogrg calibrate --rig {config.source or config.name}`"
        )
    if cal.rig != config.name:
        out.append(
            f"calibration {cal.path or ''} was made for rig '{cal.rig}', not '{config.name}': "
            f"recalibrate with `ogrg calibrate --rig {config.source or config.name}`"
        )
    serial = getattr(config.camera.config, "serial", None) if config.camera is not None else None
    if cal.camera_serial and serial and str(serial) != cal.camera_serial:
        out.append(
            f"calibration {cal.path or ''} was made with camera {cal.camera_serial}, but [camera] serial is "
            f"{serial}: recalibrate with `ogrg calibrate --rig {config.source or config.name}`"
        )
    problems = cal.above_acceptable()
    if problems:
        out.append(f"calibration {cal.path or ''} is less accurate than a good one ({'; '.join(problems)}): "
                   f"recalibrate with a rigid board plate (docs/real-rig.md)")
    return [" ".join(w.split()) for w in out]


def calibration_for_rig(
    config: RigConfig,
    now: datetime | None = None,
    warn: Callable[[str], None] | None = None,
) -> Calibration | None:
    """The calibration a rig's trials use, checked.

    A real rig (``config.is_real``) must name a calibration file that exists: else
    OgrgError says how to make one. A stale calibration, or one made for another rig, is
    used with a warning: ``warn(message)`` when given, else a ``CalibrationWarning``.
    The simulated rig uses the file's calibration only when one is named (None otherwise:
    the simulated camera keeps its own pose).
    """
    if config.calibration is None:
        if config.is_real:
            rig_file = config.source or "RIG.toml"
            raise OgrgError(
                f"rig '{config.name}' has no calibration file: run `ogrg calibrate --rig {rig_file}` and set "
                f"calibration = \"<file>\" in {rig_file}"
            )
        return None
    path = Path(config.calibration)
    if is_calibration_folder(path):
        newest = newest_calibration(path, config.name)
        if newest is None:
            raise OgrgError(
                f"rig '{config.name}': no calibration for it in {path}: run "
                f"`ogrg calibrate --rig {config.source or config.name}` (it writes there)"
            )
        cal = newest
    elif not path.is_file():
        raise OgrgError(
            f"rig '{config.name}': calibration file {path} does not exist: run "
            f"`ogrg calibrate --rig {config.source or config.name} --out {path}`"
        )
    else:
        cal = load_calibration(path)
    if cal.mode != "eye_to_hand":
        raise OgrgError(
            f"calibration file {path} is an {cal.mode} calibration; rig '{config.name}' has a fixed camera: "
            "recalibrate with `ogrg calibrate` (eye-to-hand)"
        )
    for message in calibration_warnings(cal, config, now):
        if warn is not None:
            warn(message)
        else:
            warnings.warn(message, CalibrationWarning, stacklevel=2)
    return cal


def calibrated_pose(
    config: RigConfig,
    warn: Callable[[str], None] | None = None,
    *,
    now: datetime | None = None,
) -> CameraCalibration | None:
    """The camera pose ``open_rig(config, calibration=...)`` applies: ``calibration_for_rig``'s, checked the same way.

    None for the simulated rig without a calibration file (its camera keeps its own pose).
    """
    cal = calibration_for_rig(config, now=now, warn=warn)
    if cal is None:
        return None
    assert cal.T_base_camera is not None  # an eye-to-hand calibration has one (from_dict refuses it otherwise)
    k = cal.intrinsics
    return CameraCalibration(
        T_base_camera=np.array(cal.T_base_camera, dtype=float),
        width=None if k is None else k.width,
        height=None if k is None else k.height,
        intrinsics=k,
        source=cal.path,
    )
