"""A rig: one arm, one gripper, one fixed camera, the camera's calibrated pose and the rig's safety limits.

Rigs are described by TOML files (see ``rigs/example-panda.toml``) or by the name
``sim`` for the built-in simulated Panda with a soft gripper. ``load_config`` reads a rig
file once, checking every section against the dataclass that describes it (a device's
section against its driver's config class); ``open_rig`` builds and connects the devices.
"""

from __future__ import annotations

import tomllib
import warnings
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Callable, Literal, overload

import numpy as np

from ogrg_robot.errors import OgrgError
from ogrg_robot.hardware import Arm, Camera, CameraIntrinsics, Gripper
from ogrg_robot.motion.geometry import Obstacle, Tool
from ogrg_robot.perception import SceneTruth
from ogrg_robot.registry import DriverConfig, load_driver, parse_config

# The Panda's usual ready pose: elbow up, flange pointing down, above the workspace.
PANDA_HOME_Q = (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785)
DeviceKind = Literal["arm", "gripper", "camera"]
DEVICE_KINDS: tuple[DeviceKind, ...] = ("arm", "gripper", "camera")


class CalibrationWarning(UserWarning):
    """A calibration that can be used but should be checked or redone (stale, for another rig, another image size)."""


@dataclass(frozen=True)
class Workspace:
    """An axis-aligned box in the base frame that no planned tool pose may leave.

    ``table_z`` is the table surface; the fingertips must stay ``floor_margin`` above it, and the
    arm's links, the tool's body and the held object ``clearance`` away from it and from obstacles.
    """

    lo: tuple[float, float, float] = (0.25, -0.35, 0.0)
    hi: tuple[float, float, float] = (0.80, 0.35, 0.70)
    table_z: float = 0.0
    floor_margin: float = 0.005
    clearance: float = 0.01

    def contains(self, p_base: np.ndarray) -> bool:
        p = np.asarray(p_base, dtype=float)
        return bool(np.all(p >= np.asarray(self.lo)) and np.all(p <= np.asarray(self.hi)))

    def first_outside(self, points: np.ndarray) -> str | None:
        """Where the first of ``points`` (N, 3, base frame) is outside the box, e.g. "x=0.912 (box x in [0.25,
        0.80])"; None when all are inside. The planner, the executed-path check and calibration say it alike."""
        lo, hi = np.asarray(self.lo, dtype=float), np.asarray(self.hi, dtype=float)
        p = np.asarray(points, dtype=float).reshape(-1, 3)
        outside = (p < lo) | (p > hi)
        if not outside.any():
            return None
        i, axis = np.argwhere(outside)[0]
        name = "xyz"[axis]
        return f"{name}={p[i, axis]:.3f} (box {name} in [{lo[axis]:.2f}, {hi[axis]:.2f}])"


@dataclass(frozen=True)
class Contact:
    """``[contact]`` of a rig file: what counts as touching, and what the arm's reflexes allow.

    ``guard_force_n``: the descent to a grasp stops where the contact force at the tool exceeds it, and the
    gripper closes there (a soft gripper meeting the table or the object is a handled event); 0 turns it off.
    ``collision_torque_nm`` (7 joints, or a list of one value for all) and ``collision_force_n`` (x, y, z in N
    and the torques about them in Nm, or one value) are the arm's reflex thresholds (franky's collision behaviour:
    above them the robot stops itself and needs error recovery); empty: the robot's own settings. The z force
    threshold must stay above the guard force, or the reflex fires first.
    """

    guard_force_n: float = 10.0
    collision_torque_nm: tuple[float, ...] = ()
    collision_force_n: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if not 0.0 <= self.guard_force_n:
            raise OgrgError(f"guard_force_n must be >= 0 N (0: no guard), got {self.guard_force_n}")
        for name, values, n in (("collision_torque_nm", self.collision_torque_nm, 7),
                                ("collision_force_n", self.collision_force_n, 6)):
            if len(values) not in (0, 1, n) or any(not v > 0 for v in values):
                raise OgrgError(f"{name} needs {n} positive values or one for all, got {list(values)}")
        force = self.force_thresholds
        if force is not None and self.guard_force_n and force[2] <= self.guard_force_n:
            raise OgrgError(f"the z collision force {force[2]:g} N must exceed guard_force_n "
                            f"{self.guard_force_n:g} N, or the reflex stops the descent before the guard")

    @property
    def guard(self) -> float | None:
        """The descent's guard force (N), None when turned off."""
        return self.guard_force_n or None

    @property
    def torque_thresholds(self) -> tuple[float, ...] | None:
        return _per_axis(self.collision_torque_nm, 7)

    @property
    def force_thresholds(self) -> tuple[float, ...] | None:
        return _per_axis(self.collision_force_n, 6)


def _per_axis(values: tuple[float, ...], n: int) -> tuple[float, ...] | None:
    if not values:
        return None
    return tuple(float(v) for v in (values * n if len(values) == 1 else values))


@dataclass(frozen=True)
class CalibrationBoard:
    """The ChArUco board of a rig file's ``[calibration_board]``: ``squares_x`` x ``squares_y`` squares
    of ``square_length`` metres, ArUco markers of ``marker_length`` from ``dictionary``."""

    squares_x: int = 5
    squares_y: int = 7
    square_length: float = 0.03
    marker_length: float = 0.022
    dictionary: str = "DICT_5X5_100"

    def __post_init__(self) -> None:
        if self.squares_x < 2 or self.squares_y < 2:
            raise OgrgError(f"a ChArUco board needs at least 2x2 squares, got {self.squares_x}x{self.squares_y}")
        if not 0.0 < self.marker_length < self.square_length:
            raise OgrgError(
                f"board marker_length {self.marker_length} m must be positive and below square_length {self.square_length} m"
            )


@dataclass(frozen=True)
class CameraCalibration:
    """The camera's calibrated pose as ``open_rig`` applies it.

    ``T_base_camera`` (4x4) maps camera-frame points to the robot base frame; ``width`` x
    ``height`` is the image size the calibration was made at (None: not known); ``source``
    is the file it came from, for messages; ``intrinsics``: the camera's, when the calibration
    recorded them (a simulated twin of the rig uses them).
    """

    T_base_camera: np.ndarray
    width: int | None = None
    height: int | None = None
    source: Path | None = None
    intrinsics: CameraIntrinsics | None = None


@dataclass(frozen=True)
class DeviceSpec:
    """One device of a rig file: its driver's name and its section, parsed into the driver's config class."""

    driver: str
    config: DriverConfig


@dataclass
class RigConfig:
    name: str
    driver: str | None = None  # a whole-rig driver (e.g. "sim"); else arm, gripper and camera name theirs
    arm: DeviceSpec | None = None
    gripper: DeviceSpec | None = None
    camera: DeviceSpec | None = None
    calibration: Path | None = None
    workspace: Workspace = field(default_factory=Workspace)
    speed_scale: float = 0.1  # fraction of the arm's velocity/acceleration/jerk limits
    home_q: tuple[float, ...] = PANDA_HOME_Q
    calibration_max_age_days: float = 30.0
    calibration_board: CalibrationBoard = field(default_factory=CalibrationBoard)
    tool: Tool | None = None  # the gripper on the flange; None: the URDF's Franka Hand
    obstacles: tuple[Obstacle, ...] = ()  # what the arm must not touch besides the table (a camera stand)
    place_q: tuple[float, ...] | None = None  # where the gripper opens without asking (low over the table); None: hand over
    contact: Contact = field(default_factory=Contact)  # the descent's guard force, the arm's reflex thresholds
    # A whole-rig driver's own sections of the file (e.g. the simulator's [camera]), parsed by its classes.
    driver_sections: dict[str, Any] = field(default_factory=dict)
    source: Path | None = None  # the file it was read from

    @property
    def is_real(self) -> bool:
        return self.driver != "sim"


@dataclass
class Rig:
    config: RigConfig
    arm: Arm
    gripper: Gripper
    camera: Camera
    calibration: CameraCalibration | None = None  # the one applied to the camera by open_rig

    @property
    def truth(self) -> SceneTruth | None:
        """Ground truth of the scene: only a simulated rig (ogrg_robot.sim.rig.SimRig) has it."""
        return None

    @property
    def name(self) -> str:
        return self.config.name

    @property
    def is_real(self) -> bool:
        return self.config.is_real

    def close(self) -> None:
        for device in (self.arm, self.gripper, self.camera):
            try:
                device.disconnect()
            except Exception:  # noqa: BLE001 - closing must reach every device
                pass


def sim_config(**overrides: Any) -> RigConfig:
    cfg = RigConfig(name="sim", driver="sim", speed_scale=1.0)
    for key, value in overrides.items():
        setattr(cfg, key, value)
    return cfg


# ----------------------------------------------------------------------------- rig files


@dataclass(frozen=True)
class _SafetySection:
    """``[safety]`` of a rig file."""

    workspace_min: tuple[float, float, float] = Workspace.lo
    workspace_max: tuple[float, float, float] = Workspace.hi
    table_z: float = 0.0
    speed_scale: float = 0.1
    clearance: float = Workspace.clearance  # m between the arm and the table or an obstacle


@dataclass(frozen=True)
class _RigFile:
    """The top level of a rig file."""

    name: str
    driver: str | None = None
    calibration: str | None = None  # relative to the rig file
    calibration_max_age_days: float = 30.0
    home_q: tuple[float, ...] = PANDA_HOME_Q
    arm: dict[str, Any] | None = None
    gripper: dict[str, Any] | None = None
    camera: dict[str, Any] | None = None
    safety: dict[str, Any] = field(default_factory=dict)
    calibration_board: dict[str, Any] = field(default_factory=dict)
    tool: dict[str, Any] | None = None
    obstacles: tuple[dict[str, Any], ...] = ()
    place_q: tuple[float, ...] | None = None
    contact: dict[str, Any] = field(default_factory=dict)


def load_config(path: str | Path) -> RigConfig:
    """Read a rig TOML file and check it whole; ``sim`` names the built-in simulated rig."""
    if str(path) == "sim":
        return sim_config()
    path = Path(path)
    if not path.is_file():
        raise OgrgError(f"rig file {path} does not exist; pass --rig sim or a rig TOML file (see rigs/example-panda.toml)")
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise OgrgError(f"rig file {path} is not valid TOML: {exc}") from None
    where = f"rig file {path}"
    top = parse_config(_RigFile, raw, where)
    safety = parse_config(_SafetySection, top.safety, f"{where}: [safety]")
    if not 0.0 < safety.speed_scale <= 1.0:
        raise OgrgError(f"{where}: safety.speed_scale must be in (0, 1], got {safety.speed_scale}")
    contact = parse_config(Contact, top.contact, f"{where}: [contact]")
    devices: dict[str, DeviceSpec | None] = dict.fromkeys(DEVICE_KINDS)
    sections = {"arm": top.arm, "gripper": top.gripper, "camera": top.camera}
    driver_sections: dict[str, Any] = {}
    if top.driver is not None:
        own: dict[str, type] = getattr(load_driver("rig", top.driver), "file_sections", {})
        given = [f"[{kind}]" for kind, section in sections.items() if section is not None and kind not in own]
        if given:
            mine = f" (its own: {', '.join(f'[{kind}]' for kind in own)})" if own else ""
            raise OgrgError(f"{where}: driver = \"{top.driver}\" drives the whole rig; remove {', '.join(given)}{mine}")
        driver_sections = {kind: parse_config(own[kind], section, f"{where}: [{kind}]")
                           for kind, section in sections.items() if section is not None}
    else:
        for kind, section in sections.items():
            devices[kind] = _device(kind, section or {}, f"{where}: [{kind}]", safety.speed_scale, contact)
    return RigConfig(
        name=top.name,
        driver=top.driver,
        arm=devices["arm"],
        gripper=devices["gripper"],
        camera=devices["camera"],
        calibration=None if top.calibration is None else (path.parent / top.calibration).resolve(),
        workspace=Workspace(lo=safety.workspace_min, hi=safety.workspace_max, table_z=safety.table_z,
                            clearance=safety.clearance),
        speed_scale=safety.speed_scale,
        home_q=top.home_q,
        calibration_max_age_days=top.calibration_max_age_days,
        calibration_board=parse_config(CalibrationBoard, top.calibration_board, f"{where}: [calibration_board]"),
        tool=None if top.tool is None else parse_config(Tool, top.tool, f"{where}: [tool]"),
        obstacles=tuple(parse_config(Obstacle, o, f"{where}: [[obstacles]] {i + 1}") for i, o in enumerate(top.obstacles)),
        place_q=_place_q(top.place_q, where),
        contact=contact,
        driver_sections=driver_sections,
        source=path,
    )


def _place_q(place_q: tuple[float, ...] | None, where: str) -> tuple[float, ...] | None:
    if place_q is not None and len(place_q) != 7:
        raise OgrgError(f"{where}: place_q needs 7 joint angles (rad), got {len(place_q)}")
    return place_q


def _device(kind: str, section: dict[str, Any], where: str, speed_scale: float,
            contact: Contact | None = None) -> DeviceSpec:
    """A device section, parsed into its driver's config class; the rig's speed scale caps an arm that sets none,
    and [contact]'s reflex thresholds reach an arm whose driver takes them (``collision_torque_nm``, ...)."""
    values = dict(section)
    name = values.pop("driver", None)
    if not isinstance(name, str):
        raise OgrgError(f"{where} needs a 'driver' entry, e.g. driver = \"<name>\"")
    driver = load_driver(kind, name)
    takes = {f.name for f in fields(driver.config_class)}
    if kind == "arm" and "speed_scale" in takes:
        values.setdefault("speed_scale", speed_scale)
    if kind == "arm" and contact is not None:
        for key, value in (("collision_torque_nm", contact.torque_thresholds),
                           ("collision_force_n", contact.force_thresholds)):
            if key in takes and value is not None:
                values.setdefault(key, value)
    return DeviceSpec(name, parse_config(driver.config_class, values, where, also_allowed=("driver",)))


# ----------------------------------------------------------------------------- opening a rig

DEVICE_TYPES: dict[str, type[Arm | Gripper | Camera]] = {"arm": Arm, "gripper": Gripper, "camera": Camera}


@overload
def build_device(kind: Literal["arm"], spec: DeviceSpec) -> Arm: ...
@overload
def build_device(kind: Literal["gripper"], spec: DeviceSpec) -> Gripper: ...
@overload
def build_device(kind: Literal["camera"], spec: DeviceSpec) -> Camera: ...
def build_device(kind: DeviceKind, spec: DeviceSpec) -> Arm | Gripper | Camera:
    """The device ``spec`` describes, built by its driver and not yet connected."""
    device = load_driver(kind, spec.driver).from_config(spec.config)
    base = DEVICE_TYPES[kind]
    if not isinstance(device, base):
        raise OgrgError(f"the {kind} driver '{spec.driver}' built a {type(device).__name__}, not a {base.__name__}")
    return device


def device_spec(config: RigConfig, kind: DeviceKind) -> DeviceSpec:
    spec: DeviceSpec | None = getattr(config, kind)
    if spec is None:
        raise OgrgError(f"rig '{config.name}' has no [{kind}] and no whole-rig driver")
    return spec


def open_rig(
    config: RigConfig,
    *,
    calibration: CameraCalibration | None = None,
    warn: Callable[[str], None] | None = None,
    **options: Any,
) -> Rig:
    """Build and connect the rig's devices by driver name, then put the camera at its calibrated pose.

    ``options`` go to a whole-rig driver, checked against its config class (the simulator
    takes ``seed``, ``scene``, ``camera_size``, ``T_base_camera``). ``calibration`` sets
    ``rig.camera.T_base_camera``; when its image size has another aspect ratio than the
    camera streams, ``warn(message)`` is called (default: a ``CalibrationWarning``).
    """
    if config.driver is not None:
        driver = load_driver("rig", config.driver)
        rig_options = parse_config(driver.config_class, options, f"rig driver '{config.driver}'")
        rig = driver.from_config(config, rig_options)
        if not isinstance(rig, Rig):
            raise OgrgError(f"the rig driver '{config.driver}' built a {type(rig).__name__}, not a Rig")
    elif options:
        raise OgrgError(f"rig '{config.name}' has one driver per device, which take no options "
                        f"(given: {', '.join(options)})")
    else:
        rig = _open_devices(config)
    if calibration is not None:
        try:
            _apply_calibration(rig, calibration, warn)
        except BaseException:
            rig.close()
            raise
    return rig


def _open_devices(config: RigConfig) -> Rig:
    opened: list[Arm | Gripper | Camera] = []
    try:
        arm = build_device("arm", device_spec(config, "arm"))
        arm.connect()
        opened.append(arm)
        gripper = build_device("gripper", device_spec(config, "gripper"))
        gripper.connect()
        opened.append(gripper)
        camera = build_device("camera", device_spec(config, "camera"))
        camera.connect()
    except BaseException:
        for device in opened:
            device.disconnect()
        raise
    return Rig(config=config, arm=arm, gripper=gripper, camera=camera)


def _apply_calibration(rig: Rig, calibration: CameraCalibration, warn: Callable[[str], None] | None) -> None:
    """The pose does not depend on the stream's resolution, but another aspect ratio hints at another
    camera or mode than the one calibrated: that is warned about."""
    k = rig.camera.intrinsics
    width, height = calibration.width, calibration.height
    if width is not None and height is not None and width * k.height != height * k.width:
        message = (
            f"calibration {calibration.source} was made at {width}x{height} but rig '{rig.name}' streams "
            f"{k.width}x{k.height}: check it is the same camera, or recalibrate"
        )
        if warn is not None:
            warn(message)
        else:
            warnings.warn(message, CalibrationWarning, stacklevel=3)
    rig.camera.T_base_camera = np.array(calibration.T_base_camera, dtype=float)
    rig.calibration = calibration
